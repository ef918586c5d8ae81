"""Where things are, as the robot knows it: landmarks from the map, items and the person from perception.

Perception is what the backend offers: ground truth from a truth topic (the emulated robot),
or, later, the visual stream's boxes back-projected on depth. A pose the robot does not have
is None, and the skill that needs it fails with a reason.
"""

from __future__ import annotations

import math

import numpy as np

from vexm_bt.atoms import Atom
from vexm_bt.robot.lab_map import LabMap, Landmark, PersonPlace, person_approach
from vexm_bt.robot.plane import wrap
from vexm_bt.robot.truth import TruthFeed

LOCALIZE_RANGE = 3.0  # m: the person detector's range
HAND_REACH = 0.8  # m from where a person stands that their hand can be
BODY_PLACE = 0.05  # m: a hand's pose this near the person's is their body's place (a perception without the hand)
HAND_AHEAD = 0.35  # m before a person's body that a hand held out to take something is (the lab's person: 0.33)
HAND_ASIDE = 0.24  # m to their right, likewise (the lab's person: their shoulder's 0.24)
HAND_HEIGHT = 1.1  # m up, likewise (the lab's person: 1.12)
SAME_PLACE = 0.5  # m: a person seen this near where they were last seen still stands there
# poses a truth topic or the vision checks give that are not items (the checks' hands at the person's side and beyond
# them were taken for items on the floor, and an approach to the floor went to the hand: bring 9820)
NOT_ITEMS = ("person", "hand", "person_hand", "robothand", "robot", "hanging hand", "hand beyond")


class Perception:
    """What the robot perceives now: the sensed atoms that hold (None: this perception gives no atoms) and item poses."""

    def atoms(self) -> frozenset[Atom] | None:
        return None

    def pose(self, name: str) -> np.ndarray | None:
        return None

    def sightings(self, name: str) -> list[np.ndarray]:
        """Where ``name`` has been perceived, newest first (a perception that keeps one place: that one)."""
        p = self.pose(name)
        return [] if p is None else [p]

    def stamp(self) -> float | None:
        """When the newest percept arrived (time.monotonic()), or None before any."""
        return None

    def names(self) -> list[str]:
        """The things this perception has a pose for."""
        return []

    def felt_empty(self, name: str, point: np.ndarray) -> None:
        """The hand closed on nothing, every way it was tried, where ``name`` was read at ``point`` (world): a
        perception that can stops seeing it there. (Ground truth cannot be wrong: nothing to do.)"""


class TruthPerception(Perception):
    """Perception read from a truth feed: every atom and pose the backend says holds."""

    def __init__(self, feed: TruthFeed):
        self.feed = feed

    def atoms(self) -> frozenset[Atom] | None:
        snap = self.feed.latest()
        return None if snap is None else snap.atoms

    def pose(self, name: str) -> np.ndarray | None:
        snap = self.feed.latest()
        return None if snap is None else snap.pose(name)

    def stamp(self) -> float | None:
        snap = self.feed.latest()
        return None if snap is None else snap.received

    def names(self) -> list[str]:
        snap = self.feed.latest()
        return list(snap.poses) if snap is not None else []


class Poses:
    """The source of poses the skills use."""

    def __init__(self, lab_map: LabMap, perception: Perception | None = None):
        self.map = lab_map
        self.perception = perception or Perception()
        self.person_seen: tuple[float, float, float] | None = lab_map.person.pose if lab_map.person else None
        self.facing_seen = False  # whether a hand of theirs said the way the person faces when they were last seen

    # ------------------------------------------------------------ landmarks
    def landmark(self, name: str) -> Landmark | None:
        return self.map.landmark(name)

    def known(self, name: str) -> bool:
        return name == "person" or name in self.map.landmarks

    def look_point(self, name: str) -> np.ndarray | None:
        """Where the head looks to see a landmark, the person (where last seen) or an item."""
        if name == "person":
            place = self.person()
            return None if place is None else np.array(place.look, dtype=float)
        lm = self.landmark(name)
        if lm is not None:
            return np.array(lm.look, dtype=float)
        return self.item(name)

    # ------------------------------------------------------------ the person
    def person(self) -> PersonPlace | None:
        """The person where the robot last saw them (the map's place before it has)."""
        if self.person_seen is None:
            return None
        base = self.map.person
        x, y, yaw = self.person_seen
        look_z = base.look[2] if base else 1.2
        return PersonPlace((x, y, yaw), (x, y, look_z), None, base.half if base else (0.26, 0.16))

    def see_person(self, robot_xy: tuple[float, float] | None = None, reach: float = LOCALIZE_RANGE) -> bool:
        """Update where the person is from perception (within ``reach`` of the robot, when given)."""
        p = self.perception.pose("person")
        if p is None:
            return False
        if robot_xy is not None and math.dist(robot_xy, (float(p[0]), float(p[1]))) > reach:
            return False
        yaw, self.facing_seen = self._person_yaw(p, robot_xy)
        self.person_seen = (float(p[0]), float(p[1]), yaw)
        return True

    def _person_yaw(self, p: np.ndarray, robot_xy: tuple[float, float] | None) -> tuple[float, bool]:
        """The way the person faces, and whether a hand of theirs said it: towards their hand held out in front
        when seen (where it was seen beyond them, the robot behind them: see VisionChecks._locate_hand); else a
        quarter turn clockwise from the hand hanging at their side (the lab's person takes things
        with their right hand, the left hangs). Else as last known where they stand where they were last seen, and
        towards the robot where they stand elsewhere (the way they faced at the place they walked off from says
        nothing of this one). Seen from behind, the hand held out is hidden by their body and the hanging one is
        all there is: facing it, the robot went round to their side and raised its arm to it (bring 9822, 9828)."""
        for name in ("hand", "hand beyond"):
            hand = self._hand_by(name, p)
            if hand is not None:
                return math.atan2(hand[1] - p[1], hand[0] - p[0]), True
        hanging = self._hand_by("hanging hand", p)
        if hanging is not None:
            return wrap(math.atan2(hanging[1] - p[1], hanging[0] - p[0]) - math.pi / 2), True
        last = self.person_seen
        if last is not None and (robot_xy is None or math.dist(last[:2], p[:2]) <= SAME_PLACE):
            return last[2], False
        if robot_xy is not None:
            return math.atan2(robot_xy[1] - p[1], robot_xy[0] - p[0]), False
        return 0.0, False

    def _hand_by(self, name: str, p: np.ndarray) -> np.ndarray | None:
        """Perception's pose of the person's hand ``name`` where it is a hand of the person at ``p``: apart from their
        body's place (BODY_PLACE) and within HAND_REACH of it; else None."""
        hand = self.perception.pose(name)
        return hand if hand is not None and BODY_PLACE < math.dist(hand[:2], p[:2]) <= HAND_REACH else None

    def face_away_from(self, robot_xy: tuple[float, float]) -> None:
        """Where no hand of theirs said the way the person faces: take it that they face away from the robot at
        ``robot_xy`` (seen close with none of their hands in view, it faces their back)."""
        if self.person_seen is not None and not self.facing_seen:
            px, py, _ = self.person_seen
            self.person_seen = (px, py, math.atan2(py - robot_xy[1], px - robot_xy[0]))

    def person_approach(self) -> tuple[float, float, float] | None:
        place = self.person()
        if place is None:
            return None
        if self.map.person is not None and self.map.person.approach is not None and self.person_seen == self.map.person.pose:
            return self.map.person.approach
        return person_approach(place.pose, place.half)

    def person_hand(self) -> np.ndarray | None:
        """The person's hand held out, where perception has it; else, where a hand of theirs said the way they face,
        where their right hand held out to take something would be (HAND_AHEAD before them, HAND_ASIDE to their
        right, at HAND_HEIGHT: the lab's person takes things with their right hand); else where the
        person is (a perception of the person without their hand gives their body's place), or None. From 0.85 m
        before a person the stream saw only the hand hanging at their side, and ten raise-arms aimed at their body
        (bring 9822); at their hand, the hand is seen at the gripper and the next raise-arm aims there."""
        if self.person_hand_seen() or not self.facing_seen or self.person_seen is None:
            return self.perception.pose("hand")
        x, y, facing = self.person_seen
        c, s = math.cos(facing), math.sin(facing)
        return np.array([x + HAND_AHEAD * c + HAND_ASIDE * s, y + HAND_AHEAD * s - HAND_ASIDE * c, HAND_HEIGHT])

    def person_hand_seen(self) -> bool:
        """Whether perception has the person's hand held out apart from the person themselves."""
        hand, person = self.perception.pose("hand"), self.perception.pose("person")
        return hand is not None and (person is None or math.dist(hand[:2], person[:2]) > BODY_PLACE)

    # ------------------------------------------------------------ items
    def item(self, name: str, on: str | None = None) -> np.ndarray | None:
        """Where an item is: where perception last put it; with ``on`` (where the plan believes it lies: a surface,
        a container, the floor), the newest place it was perceived at over that in the map, where there is one. A
        repair believed a hammer dropped by the toolbox on the floor, where a search had seen it, but a false
        detection of it on the table came after, and ten grasps from the floor aimed there, out of reach."""
        if on is not None:
            for p in self.perception.sightings(name):
                under = self.map.support_under(float(p[0]), float(p[1]), float(p[2]))
                if under is not None and under[0] == on:
                    return p
        return self.perception.pose(name)

    def holds(self, atom: Atom) -> bool | None:
        """Whether perception says ``atom`` holds (None when it gives no atoms)."""
        atoms = self.perception.atoms()
        return None if atoms is None else atom in atoms

    def seen(self, name: str) -> bool | None:
        return self.holds(Atom("found", ("robot", name)))

    def items_on(self, surface: str) -> list[str]:
        atoms = self.perception.atoms()
        if atoms is None:  # a perception of poses only (the vision checks'): what was last seen over the surface in the map
            out = []
            for n in self.perception.names():
                # as a grasp from there aims (:meth:`item`): a spray bottle seen dropped by the shelf, then read in a
                # glimpse at the person's side, was on the floor to the grasp and nowhere to the approach (bring 9820)
                p = self.item(n, surface) if n not in NOT_ITEMS else None
                under = self.map.support_under(float(p[0]), float(p[1]), float(p[2])) if p is not None else None
                if under is not None and under[0] == surface:
                    out.append(n)
            return sorted(out)
        return sorted(a.args[0] for a in atoms if a.predicate == "on" and a.args[1] == surface)

    def held_by_robot(self) -> str | None | bool:
        """What the robot's hand holds per perception; False when perception cannot tell."""
        atoms = self.perception.atoms()
        if atoms is None:
            return False
        held = [a.args[1] for a in atoms if a.predicate == "holding" and a.args[0] == "robot"]
        return held[0] if held else None

    def others(self, item: str) -> list[np.ndarray]:
        """Where the other items are (for a free spot)."""
        names = [n for n in self.perception.names() if n != item and n not in NOT_ITEMS]
        return [p for p in (self.item(n) for n in names) if p is not None]
