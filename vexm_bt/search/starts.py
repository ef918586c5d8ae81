"""Where a search starts: the failures of the lab's plans that leave the primal object out of view.

Each maker changes a copy of the scene as the failure would (an item falls to the floor,
the person walks off) and puts the robot where the failure leaves it, head included. It
returns None when its draw does not fit the room; the environment draws again, and also
rejects starts from which the target is already in the mental map.

- ``fell``: a grasp or lift slipped; the item lies on the floor near the pose the robot
  had at the table or shelf; the robot is still there looking at the surface, or has
  already turned and driven off.
- ``base_short``: the base stopped 0.5-2.2 m short of the table or shelf; the head is set
  as if it had arrived, looking down at the floor in front.
- ``base_turned``: the base reached the table or shelf but faces away from it.
- ``person_moved``: the person walked to another place; the robot looks where they were.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from vexm_bt.drivers.base import PanTiltLimits
from vexm_bt.robot.body import head_angles, to_base
from vexm_bt.search.scene import ITEM_CLASSES, SOURCES, Scene, item_box, place_boxes, pose_free, rects_overlap, robot_rect
from vexm_bt.sim.geometry import Rect, wrap
from vexm_bt.sim.layout import person_yaw

START_KINDS = ("fell", "base_short", "base_turned", "person_moved")
DEFAULT_TILT = math.radians(-20)  # the head's resting tilt (vexm_bt.sim.robot.RobotBody)
LIMITS = PanTiltLimits()


@dataclasses.dataclass
class Start:
    """A search's first state: the changed scene, the robot's pose and head, and the target."""

    kind: str
    scene: Scene
    target: str
    pose: tuple[float, float, float]
    head: tuple[float, float]
    # what the failure moved, for a world that replays the start: (item, x, y, yaw) of a fallen item
    # (upright, its bottom on the floor), or ("person", x, y, facing) for the person; None when nothing moved
    moved: tuple[str, float, float, float] | None = None


def clamp_head(pan: float, tilt: float) -> tuple[float, float]:
    """Head angles inside the PTU-46's ranges."""
    return (float(np.clip(pan, LIMITS.pan_min, LIMITS.pan_max)), float(np.clip(tilt, LIMITS.tilt_min, LIMITS.tilt_max)))


def aim(pose: tuple[float, float, float], point) -> tuple[float, float]:
    """Pan and tilt that put a world point on the optical axis (the robot's head kinematics), clamped."""
    return clamp_head(*head_angles(to_base(pose, point)))


def _jittered(pose: tuple[float, float, float], rng: np.random.Generator, xy: float, yaw: float) -> tuple[float, float, float]:
    x, y, h = pose
    return (x + rng.uniform(-xy, xy), y + rng.uniform(-xy, xy), wrap(h + rng.uniform(-yaw, yaw)))


def _source_target(scene: Scene, rng: np.random.Generator) -> tuple[str, str] | None:
    pairs = [(item, prop) for prop in SOURCES for item in scene.items_on(prop)]
    if not pairs:
        return None
    return pairs[int(rng.integers(len(pairs)))]


def fell(scene: Scene, rng: np.random.Generator) -> Start | None:
    items = [n for n, t in scene.things.items() if t.cls in ITEM_CLASSES]
    target = items[int(rng.integers(len(items)))]
    thing = scene.things[target]
    source = thing.where if thing.where in SOURCES else SOURCES[int(rng.integers(len(SOURCES)))]
    prop = scene.layout.props[source]
    pose = _jittered(prop.approach_pose(), rng, 0.05, 0.05)
    if not pose_free(scene, *pose):
        return None
    # where it lands: anywhere around the robot, a short fall away, on open floor
    bearing, dist = rng.uniform(-math.pi, math.pi), rng.uniform(0.35, 1.2)
    fx, fy = pose[0] + dist * math.cos(pose[2] + bearing), pose[1] + dist * math.sin(pose[2] + bearing)
    plan = scene.layout.items[target]
    yaw = float(rng.uniform(-math.pi, math.pi))
    cx, cy, _, hx, hy, _, _ = place_boxes(thing.local, fx, fy, yaw)[0]
    fp = Rect(cx, cy, hx, hy, yaw)
    room = scene.room
    if not all(room.contains(cx, cy, -0.05) for cx, cy in fp.corners()):
        return None
    if rects_overlap(fp, robot_rect(*pose, 0.03)):
        return None
    # it may come to rest under the table, between its legs, but never inside a solid prop
    if any(rects_overlap(fp, t.rect.grown(0.02)) for n, t in scene.things.items() if t.rect is not None and n != "table"):
        return None
    thing.boxes = item_box(plan, fx, fy, 0.0, yaw, local=thing.local)
    thing.where = "floor"
    if rng.random() < 0.6:
        head = aim(pose, prop.look_point())  # still looking at the surface it was working at
    else:
        # it slipped out of the hand as the robot drove off: turned and moved on
        turn = rng.choice([-1.0, 1.0]) * rng.uniform(math.radians(60), math.pi)
        h = wrap(pose[2] + turn)
        step = rng.uniform(0.3, 1.0)
        moved = (pose[0] + step * math.cos(h), pose[1] + step * math.sin(h), h)
        if not pose_free(scene, *moved) or rects_overlap(fp, robot_rect(*moved, 0.03)):
            return None
        pose, head = moved, (0.0, DEFAULT_TILT)
    return Start("fell", scene, target, pose, head, (target, fx, fy, yaw))


def _arrival_head(scene: Scene, prop_name: str) -> tuple[tuple[float, float, float], tuple[float, float]]:
    prop = scene.layout.props[prop_name]
    arrived = prop.approach_pose()
    return arrived, aim(arrived, prop.look_point())


def base_short(scene: Scene, rng: np.random.Generator) -> Start | None:
    pick = _source_target(scene, rng)
    if pick is None:
        return None
    target, source = pick
    (ax, ay, ah), head = _arrival_head(scene, source)
    back, side = rng.uniform(0.5, 2.2), rng.uniform(-0.4, 0.4)
    x = ax - back * math.cos(ah) - side * math.sin(ah)
    y = ay - back * math.sin(ah) + side * math.cos(ah)
    pose = (x, y, wrap(ah + rng.uniform(math.radians(-25), math.radians(25))))
    if not pose_free(scene, *pose):
        return None
    return Start("base_short", scene, target, pose, (head[0] + rng.uniform(-0.1, 0.1), head[1]))


def base_turned(scene: Scene, rng: np.random.Generator) -> Start | None:
    pick = _source_target(scene, rng)
    if pick is None:
        return None
    target, source = pick
    arrived, head = _arrival_head(scene, source)
    turn = rng.choice([-1.0, 1.0]) * rng.uniform(math.radians(50), math.pi)
    pose = _jittered((arrived[0], arrived[1], wrap(arrived[2] + turn)), rng, 0.1, 0.0)
    if not pose_free(scene, *pose):
        return None
    return Start("base_turned", scene, target, pose, head)


def person_moved(scene: Scene, rng: np.random.Generator) -> Start | None:
    layout = scene.layout
    person = layout.props["person"]
    if rng.random() < 0.6:
        pose = _jittered(person.approach_pose(), rng, 0.08, 0.1)  # it came to hand something over
    else:
        others = [p for n, p in layout.landmarks().items() if n in ("table", "shelf", "toolbox")]
        pose = (
            _jittered(others[int(rng.integers(len(others)))].approach_pose(), rng, 0.08, 0.1)
            if rng.random() < 0.75
            else layout.robot
        )
    if not pose_free(scene, *pose):
        return None
    head = aim(pose, person.look_point())
    places = [p for k, p in enumerate(layout.person_places) if k != layout.person_place]
    if rng.random() < 0.7:
        px, py, facing = places[int(rng.integers(len(places)))]
        px, py, facing = px + rng.uniform(-0.15, 0.15), py + rng.uniform(-0.15, 0.15), facing + rng.uniform(-0.5, 0.5)
    else:
        w, d = layout.room["size"]
        px, py, facing = (
            rng.uniform(-w / 2 + 0.4, w / 2 - 0.4),
            rng.uniform(-d / 2 + 0.4, d / 2 - 0.4),
            rng.uniform(-math.pi, math.pi),
        )
    yaw = person_yaw(facing)
    rect = Rect(px, py, *person.spec.half, yaw)
    room = scene.room
    if not all(room.contains(cx, cy, -0.05) for cx, cy in rect.corners()):
        return None
    if rects_overlap(rect, robot_rect(*pose, 0.3)):
        return None
    if any(rects_overlap(rect, t.rect.grown(0.05)) for n, t in scene.things.items() if t.rect is not None and n != "person"):
        return None
    thing = scene.things["person"]
    thing.boxes, thing.rect = place_boxes(thing.local, px, py, yaw), rect
    return Start("person_moved", scene, "person", pose, head, ("person", px, py, facing))


MAKERS: dict[str, Callable[[Scene, np.random.Generator], Start | None]] = {
    "fell": fell,
    "base_short": base_short,
    "base_turned": base_turned,
    "person_moved": person_moved,
}
