"""Where the robot stands, read from its odometry against the map: CloseTo and InFront of mapped landmarks.

Why not from pixels: at the standoff of an approach (0.5-0.7 m) a door, a wall-side shelf or a
table edge fills the frame even with the head at its lowest tilt, so the image says "something
flat and near", not which landmark it is (measured at the start spot, seeds 0-5: the door's
detection probability 0.00-0.95, two of six frames one uniform grey; docs/vision.md). The robot's
own place is what localisation is for: in the simulator a base that stops short or ends turned
away moves the odometry as it moves the robot; on a robot, whose odometry does not see the wheels
slip, the vision checks first match the depth against the map after every drive
(vexm_bt/robot/relocalize.py), so these checks see those faults either way. Everything about items,
hands, the person and containers stays with the visual stream.

The readings are the simulator's ground-truth readings (:mod:`vexm_bt.sim.truth` takes its
thresholds from here), computed on the map's footprints instead of the scene's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from vexm_bt.atoms import Atom
from vexm_bt.planning.vocabulary import PLACE_PREDICATES
from vexm_bt.robot.plane import Rect, wrap

CLOSE = 0.85  # m, robot centre to a landmark's footprint: the standoff of an approach is 0.5-0.7
FACING = math.radians(30)  # the landmark's centre within this of the base's heading
FACING_RANGE = 2.0  # m, and its footprint within this of the robot's centre
HANDS_CLOSE = 0.25  # m, the robot's grasp point to the person's hand
FLOOR_REACH = 1.0  # m: an item on the floor this near makes the floor "close" (sim/truth.py reads it from here)


def answers(atom: Atom, footprints: Mapping[str, Rect]) -> bool:
    """Whether the atom is about the robot's place relative to a mapped landmark (or the floor)."""
    return (atom.predicate in PLACE_PREDICATES and len(atom.args) == 2 and atom.args[0] == "robot"
            and (atom.args[1] in footprints or atom.args[1] == "floor"))


def close_to(x: float, y: float, rect: Rect) -> bool:
    return rect.distance(x, y) <= CLOSE


def in_front(x: float, y: float, yaw: float, rect: Rect) -> bool:
    bearing = wrap(math.atan2(rect.cy - y, rect.cx - x) - yaw)
    return abs(bearing) <= FACING and rect.distance(x, y) <= FACING_RANGE


def near_no_landmark(x: float, y: float, footprints: Mapping[str, Rect]) -> bool:
    """The floor counts as "close" where the robot is close to nothing else (see sim/truth.py)."""
    return not any(close_to(x, y, r) for n, r in footprints.items() if n != "floor")


def probability(atom: Atom, pose: tuple[float, float, float], footprints: Mapping[str, Rect]) -> float:
    """1.0 or 0.0 for an atom that :func:`answers` accepts, from the pose (x, y, yaw) and the footprints.
    For the floor only the "near no landmark" half is read here; an item lying on the floor within
    reach is the visual stream's to see (the caller takes the larger of the two)."""
    x, y, yaw = pose
    target = atom.args[1]
    if target == "floor":
        return 1.0 if near_no_landmark(x, y, footprints) else 0.0
    rect = footprints[target]
    if atom.predicate == "closeto":
        return 1.0 if close_to(x, y, rect) else 0.0
    return 1.0 if in_front(x, y, yaw, rect) else 0.0
