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
from vexm_bt.robot.truth import TruthFeed

LOCALIZE_RANGE = 3.0  # m: the person detector's range
NOT_ITEMS = ("person", "hand", "person_hand", "robothand", "robot")  # poses a truth topic gives that are not items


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
        yaw = self._person_yaw(p)
        self.person_seen = (float(p[0]), float(p[1]), yaw)
        return True

    def _person_yaw(self, p: np.ndarray) -> float:
        """The way the person faces: towards their hand (held out in front) when seen, else as last known."""
        hand = self.perception.pose("hand")
        if hand is not None and math.dist(hand[:2], p[:2]) > 0.05:
            return math.atan2(hand[1] - p[1], hand[0] - p[0])
        return self.person_seen[2] if self.person_seen else 0.0

    def person_approach(self) -> tuple[float, float, float] | None:
        place = self.person()
        if place is None:
            return None
        if self.map.person is not None and self.map.person.approach is not None and self.person_seen == self.map.person.pose:
            return self.map.person.approach
        return person_approach(place.pose, place.half)

    def person_hand(self) -> np.ndarray | None:
        return self.perception.pose("hand")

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
        if atoms is None:  # a perception of poses only (the vision checks'): what lies over the surface in the map
            out = []
            for n in self.perception.names():
                p = self.item(n) if n not in NOT_ITEMS else None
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
