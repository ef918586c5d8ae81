"""The scripted visual search on the robot: sweep the head, then turn the base in place, over the drivers.

The same script as the simulator's scan (:func:`scan_script`; :mod:`vexm_bt.worlds.sim_scan` imports it
from here). Each search step is one egocentric move (the head through :data:`SWEEP`, or a turn of
:data:`TURN`), RUNNING while the device moves, then a look for the target in a view newer than the move.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from vexm_bt.drivers.goals import GoalHandle, GoalStatus, PhasedGoal, look_outcome
from vexm_bt.records import SearchHandle
from vexm_bt.robot.body import NEUTRAL_TILT
from vexm_bt.robot.motion import DriveGoal, move_head, point_head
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


VISITED_NEAR = 0.6  # m: a landmark whose stance the base is this near has been swept already
AROUND_STANDOFF = 0.9  # m from where an item was let go that the stances looking round it stand
AROUND_HEADINGS = 8  # stances tried round it
AROUND_APART = math.radians(100)  # the least bearing from the base's own, seen from the point, of a stance round it
STAND_BACK = 1.3  # m from a hand something was handed to that a search for it looks from (the depth reads from 0.8 m)
BACK_BEARINGS = tuple(math.radians(a) for a in (0, 30, -30, 60, -60))  # off the line through the base, tried in turn


@dataclasses.dataclass(frozen=True)
class Visit:
    """A place the robot's scan goes to once the sweep where it stands is done: a landmark's stance, and the points
    to look at there (the middle of each surface things rest on, of a container's inside)."""

    name: str
    stance: tuple[float, float, float]
    points: tuple[tuple[float, float, float], ...]


def places_to_visit(lab_map, at: Sequence[float], can_stand: Callable[[float, float, float], bool] = lambda x, y, yaw: True
                    ) -> list[Visit]:
    """The map's landmarks that something may lie on or in, nearest stance first, but the one the base stands at and
    those whose stance ``can_stand`` refuses (a chair's stance beside the table: the base turning there hits the table,
    and the P3-DX's wheels stall)."""
    out = []
    for name, mark in lab_map.landmarks.items():
        if name == "floor" or mark.approach is None or not can_stand(*mark.approach):
            continue
        points = [(r.centre[0], r.centre[1], r.z) for r in mark.supports]
        if mark.inner is not None:
            points.append((mark.inner.centre[0], mark.inner.centre[1], mark.inner.z0))
        if points and math.dist(mark.approach[:2], at[:2]) > VISITED_NEAR:
            out.append(Visit(name, tuple(mark.approach), tuple(points)))
    return sorted(out, key=lambda v: math.dist(v.stance[:2], at[:2]))


def around(point: Sequence[float], at: Sequence[float], can_stand: Callable[[float, float, float], bool] = lambda x, y, yaw: True
           ) -> list[Visit]:
    """Stances AROUND_STANDOFF round a point on the floor (where an item was let go), facing it, from the far side
    first (at least AROUND_APART round from the base's own bearing), that ``can_stand`` allows: up to two. A spanner
    let go over the toolbox's wall fell behind its open lid, hidden from where the robot stood, and 30 steps of
    sweeps there and tours of the table and the shelf never saw it (put-away 9841 in the robot world)."""
    px, py = float(point[0]), float(point[1])
    own = math.atan2(at[1] - py, at[0] - px)
    out = []
    for k in range(AROUND_HEADINGS):
        a = own + 2 * math.pi * k / AROUND_HEADINGS
        x, y, yaw = px + AROUND_STANDOFF * math.cos(a), py + AROUND_STANDOFF * math.sin(a), wrap(a + math.pi)
        if abs(wrap(a - own)) >= AROUND_APART and can_stand(x, y, yaw):
            out.append((-abs(wrap(a - own)), Visit("round where it fell", (x, y, yaw), ((px, py, 0.0),))))
    return [v for _, v in sorted(out, key=lambda kv: kv[0])][:2]


def back_from(point: Sequence[float], at: Sequence[float], can_stand: Callable[[float, float, float], bool] = lambda x, y, yaw: True
              ) -> list[Visit]:
    """A stance STAND_BACK from a point held up (where the fingers let go of an item at the person's hand), on the
    side of it where the base stands, facing it, looking at it there: the first that ``can_stand`` allows, or none.
    A spray bottle handed over was in the person's hand, 0.35 m before the camera: no depth there, the hand and
    the bottle too near to be recognised; the sweeps where the robot stood and the tour round the room's furniture
    never looked at the person again (bring 9820 in the robot world)."""
    px, py, pz = (float(v) for v in point[:3])
    own = math.atan2(at[1] - py, at[0] - px)
    for off in BACK_BEARINGS:
        a = own + off
        x, y, yaw = px + STAND_BACK * math.cos(a), py + STAND_BACK * math.sin(a), wrap(a + math.pi)
        if can_stand(x, y, yaw):
            return [Visit("back from the hand it was given to", (x, y, yaw), ((px, py, pz),))]
    return []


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


class RobotSearch(SearchHandle):
    """A search over the robot's drivers: it folds an arm left held out first (after a grasp, a lift or a hand-over
    the arm hides the floor in front of the base, where a slipped or dropped item lies; a later plan lowers a stowed
    arm again at no cost), then looks before it moves (the target may be in view already). ``sight(target)`` is
    one look, a goal; subclasses alternate looks and moves in ``_poll`` once :meth:`_folded` says the fold is done."""

    def __init__(self, robot, target: str, budget: int, sight: Callable[[str], GoalHandle]):
        super().__init__(target, budget)
        self.robot, self.sight = robot, sight
        self.moves_failed: list[str] = []  # the steps whose move failed (each then looked from where it stopped)
        self.stowing: GoalHandle | None = robot.stow()()
        self.current: GoalHandle | None = sight(target) if self.stowing is None else None
        self.looking = True

    def _folded(self) -> bool:
        """Poll the fold of the arm; True once it is done and the first look has been polled since (the search's
        own steps may go on), False while it folds, when it failed (the search failed) or its look just began."""
        if self.stowing is None:
            return True
        status = self.stowing.poll()
        if status is not GoalStatus.RUNNING:
            if status is not GoalStatus.SUCCEEDED:
                self.fail(f"search: stowing the arm: {self.stowing.reason}")
            else:
                self.stowing, self.current = None, self.sight(self.target)  # a view after the arm moved
        return False

    def _ended(self) -> bool:
        """Poll the fold, then the goal in flight; True once it has ended. A move that failed is noted and the search
        looks from where it stopped, as a drive of the tour does: a turn in place that stalled the P2OS's wheels
        against the table ended the whole search, and the run (served bring seed 3 of 2026-12-23)."""
        if not self._folded():
            return False
        status = self.current.poll()
        if status is GoalStatus.RUNNING:
            return False
        if not self.looking and status is not GoalStatus.SUCCEEDED:
            self.moves_failed.append(f"{self.last_action}: {self.current.reason}")
        return True

    def _looked(self) -> tuple | None:
        """The result of the look just ended, where the search goes on; None where it ended the search: the look cut
        short, the target seen (then what is perceived about it is the search's), or the budget spent."""
        result = look_outcome(self.current)
        if result is None:  # it could not look (cancelled)
            self.fail(f"search: the look ended: {self.current.reason}")
            return None
        p, perceived = result[:2]
        self.target_probability = p
        if p >= 0.5:
            self.perceived = perceived
            self.succeed()
            return None
        if self.steps >= self.budget:
            self.fail(f"{self.target} not found in {self.budget} search steps")
            return None
        return result

    def _cancel(self) -> None:
        for goal in (self.stowing, self.current):
            if goal is not None:
                goal.cancel()


def visit_goal(robot, visit: Visit, looks_at: Sequence[float], name: str) -> PhasedGoal:
    """Go to a visit's stance (the head level on the way) and look at a point there."""
    point = np.array(looks_at, dtype=float)
    return PhasedGoal(name, [robot.head_to(0.0, NEUTRAL_TILT), robot.drive(lambda: visit.stance, f"drive to {visit.name}"),
                             robot.look_at(lambda: point)])


class RobotScan(RobotSearch):
    """The scan through the drivers; ``sight(target)`` is one look: a goal whose ``result`` is (p(target in view),
    what is perceived about it where it is seen), taken after the last move.

    Where ``visits`` are given (an item's search: :func:`places_to_visit`), the turn that ends the first sweep
    becomes a tour: the base drives to each place in turn and the head looks at each of its surfaces, one step
    each; then the script goes on where the tour ended. An item is not always where the task's problem put it,
    and from a few metres it is too small to recognise (a hammer on the shelf was not found in 30 steps of
    sweeps and turns from the table)."""

    policy = "scan"

    def __init__(self, robot, target: str, budget: int,
                 sight: Callable[[str], GoalHandle], visits: Sequence[Visit] = ()):
        super().__init__(robot, target, budget, sight)
        self.visits = list(visits)
        self._looks: list[tuple[float, float, float]] = []  # the surfaces left to look at where the tour is
        self._visiting = False  # the move in flight is a drive of the tour
        self._touring = False  # the tour has begun and places are left
        self.script = scan_script()

    def _move(self) -> GoalHandle:
        r = self.robot
        self._visiting = False
        if self._looks:  # the next surface of the place the tour is at
            self.last_action = "look-at"
            return point_head(r.dev.head, r.pose(), np.array(self._looks.pop(0)))
        if not self._touring:
            action, pan, tilt = next(self.script)
            self._touring = action == "turn-left" and bool(self.visits)  # the first sweep is done: the tour instead
        if self._touring:
            visit = self.visits.pop(0)
            self._touring = bool(self.visits)  # after the last place the script goes on (a sweep where it ended)
            first, *self._looks = visit.points
            self.last_action, self._visiting = f"visit {visit.name}", True
            return visit_goal(r, visit, first, self.last_action)
        self.last_action = action
        if action == "turn-left":
            _, _, yaw = r.pose()
            # the head comes round first, then the base turns (one goal per device at a time)
            self._after_turn = move_head(r.dev.head, 0.0, TURN_TILT)
            return DriveGoal(r.dev.base, r.where, [], wrap(yaw + TURN), "search turn", free=r.free_pose)
        return move_head(r.dev.head, pan, tilt)

    def _poll(self) -> None:
        if not self._ended():
            return
        if self.looking:
            if self._looked() is not None:
                self.current, self.looking = self._move(), False
            return
        after = getattr(self, "_after_turn", None)
        if after is not None:
            self._after_turn = None
            self.current = after
            return
        self.steps += 1
        self.current, self.looking = self.sight(self.target), True
