"""The lab as the search environment sees it: every thing a set of yaw-oriented 3-D boxes, plus obstacles.

Built from a :class:`vexm_bt.sim.layout.Layout` without pybullet: each primitive part of a
prop becomes its bounding box in the prop's frame (links in their rest pose: a closed door,
a closed lid, hanging arms), each item one box around all its parts. Distractors are
kept as occluders with no class: the detector does not know them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from vexm_bt.errors import VexmError
from vexm_bt.planning.vocabulary import lab
from vexm_bt.sim.geometry import Rect, rect_overlap
from vexm_bt.sim.layout import ItemPlan, Layout, Prop, load_description, make_layout
from vexm_bt.sim.robot import HALF_LENGTH, HALF_WIDTH
from vexm_bt.sim.shapes import Part, parts_extent

ITEM_CLASSES = lab().items
SOURCES = ("table", "shelf")  # where the lab's items are fetched from
LAYOUT_TRIES = 40  # a seed whose arrangement fails is replaced by derived seeds, this many at most


@dataclasses.dataclass
class Thing:
    """A named thing made of boxes (rows of cx, cy, cz, hx, hy, hz, yaw); ``cls`` None means undetectable."""

    name: str
    cls: str | None
    boxes: np.ndarray
    where: str = ""  # for items: the prop it rests on or in
    rect: Rect | None = None  # footprint, for props that block the base
    local: np.ndarray | None = None  # boxes in the thing's own frame (cx, cy, cz, hx, hy, hz), to move it cheaply


def _local_boxes(parts: Sequence[Part], offset: Sequence[float] = (0.0, 0.0, 0.0)) -> list[tuple[float, ...]]:
    out = []
    for part in parts:
        x0, y0, z0, x1, y1, z1 = parts_extent([part])
        out.append(
            (
                (x0 + x1) / 2 + offset[0],
                (y0 + y1) / 2 + offset[1],
                (z0 + z1) / 2 + offset[2],
                (x1 - x0) / 2,
                (y1 - y0) / 2,
                (z1 - z0) / 2,
            )
        )
    return out


def prop_local_boxes(prop: Prop) -> np.ndarray:
    """The prop's parts as boxes in its own frame (links in their rest pose)."""
    local = _local_boxes(prop.spec.base)
    origins: list[tuple[float, float, float]] = []
    for link in prop.spec.links:
        # rest pose: a link's frame is its parent's translated by the joint origin
        px, py, pz = origins[link.parent] if link.parent >= 0 else (0.0, 0.0, 0.0)
        origin = (px + link.pos[0], py + link.pos[1], pz + link.pos[2])
        origins.append(origin)
        local += _local_boxes(link.parts, origin)
    return np.array(local, dtype=float).reshape(-1, 6)


def place_boxes(local: np.ndarray, x: float, y: float, yaw: float, z: float = 0.0) -> np.ndarray:
    """Boxes given in a frame at (x, y, z) turned by yaw, as world rows (cx, cy, cz, hx, hy, hz, yaw)."""
    c, s = math.cos(yaw), math.sin(yaw)
    out = np.empty((len(local), 7))
    out[:, 0] = x + c * local[:, 0] - s * local[:, 1]
    out[:, 1] = y + s * local[:, 0] + c * local[:, 1]
    out[:, 2] = z + local[:, 2]
    out[:, 3:6] = local[:, 3:6]
    out[:, 6] = yaw
    return out


def prop_boxes(prop: Prop, x: float | None = None, y: float | None = None, yaw: float | None = None) -> np.ndarray:
    """The prop's parts as world boxes, optionally at another pose (a person who walked)."""
    return place_boxes(
        prop_local_boxes(prop), prop.x if x is None else x, prop.y if y is None else y, prop.yaw if yaw is None else yaw
    )


def item_local_box(plan: ItemPlan) -> np.ndarray:
    """One box around all of an item's parts, in the item's frame."""
    x0, y0, z0, x1, y1, z1 = parts_extent(plan.parts)
    return np.array([[(x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2, (x1 - x0) / 2, (y1 - y0) / 2, (z1 - z0) / 2]])


def item_box(
    plan: ItemPlan,
    x: float | None = None,
    y: float | None = None,
    z: float | None = None,
    yaw: float | None = None,
    local: np.ndarray | None = None,
) -> np.ndarray:
    """One world box around an item, optionally moved (an item that fell)."""
    local = item_local_box(plan) if local is None else local
    return place_boxes(
        local,
        plan.x if x is None else x,
        plan.y if y is None else y,
        plan.yaw if yaw is None else yaw,
        plan.z if z is None else z,
    )


@dataclasses.dataclass
class Scene:
    """Things, the room and the robot's nominal poses for one layout."""

    layout: Layout
    things: dict[str, Thing]

    @property
    def room(self) -> Rect:
        return self.layout.room_rect

    @property
    def floor_extent(self) -> tuple[float, float]:
        """The room's half sizes (it is centred at the origin): where the camera's floor rays may land."""
        w, d = self.layout.room["size"]
        return w / 2, d / 2

    def obstacles(self) -> list[Rect]:
        return [t.rect for t in self.things.values() if t.rect is not None]

    def items_on(self, prop: str) -> list[str]:
        return [n for n, t in self.things.items() if t.cls in ITEM_CLASSES and t.where == prop]

    def copy(self) -> Scene:
        """A copy whose things can be moved without touching the cached original."""
        things = {n: dataclasses.replace(t, boxes=t.boxes.copy()) for n, t in self.things.items()}
        return Scene(self.layout, things)


def build_scene(layout: Layout) -> Scene:
    """The search environment's view of a layout."""
    things: dict[str, Thing] = {}
    for name, prop in layout.props.items():
        if name == "floor":
            continue  # the floor is not drawn: it would cover half of every map
        # the door sits in the wall: its footprint pokes out of the room and never blocks the base
        local = prop_local_boxes(prop)
        things[name] = Thing(
            name, name, place_boxes(local, prop.x, prop.y, prop.yaw), rect=None if name == "door" else prop.rect, local=local
        )
    for name, plan in layout.items.items():
        if plan.where in ("robot", "person"):
            continue  # held things move with their holder; searches start with none held
        local = item_local_box(plan)
        things[name] = Thing(name, plan.cls, item_box(plan, local=local), where=plan.where, local=local)
    for plan in layout.distractors:
        things[plan.name] = Thing(plan.name, None, item_box(plan), where=plan.where)
    return Scene(layout, things)


def robot_rect(x: float, y: float, yaw: float, margin: float = 0.02) -> Rect:
    return Rect(x, y, HALF_LENGTH + margin, HALF_WIDTH + margin, yaw)


def _radius(r: Rect) -> float:
    return math.hypot(r.hx, r.hy)


def rects_overlap(a: Rect, b: Rect) -> bool:
    """Oriented rectangles overlap; the bounding-circle test first, as most pairs are far apart."""
    if math.hypot(a.cx - b.cx, a.cy - b.cy) > _radius(a) + _radius(b):
        return False
    return rect_overlap(a, b)


def pose_free(scene: Scene, x: float, y: float, yaw: float, margin: float = 0.02) -> bool:
    """Whether the base fits at this pose: inside the room and clear of every prop and the person."""
    fp = robot_rect(x, y, yaw, margin)
    w, d = scene.layout.room["size"]
    # the room is axis-aligned at the origin: the footprint's extent along x and y must fit in it
    ex = abs(math.cos(yaw)) * fp.hx + abs(math.sin(yaw)) * fp.hy
    ey = abs(math.sin(yaw)) * fp.hx + abs(math.cos(yaw)) * fp.hy
    if abs(x) + ex > w / 2 - 0.02 or abs(y) + ey > d / 2 - 0.02:
        return False
    return not any(rects_overlap(fp, r) for r in scene.obstacles())


class SceneCache:
    """Scenes by layout seed, built once: making a layout costs tens of milliseconds."""

    def __init__(self, max_size: int = 4096):
        self.max_size = max_size
        self._description = load_description()
        self._scenes: dict[int, Scene] = {}

    def get(self, seed: int) -> Scene:
        scene = self._scenes.get(seed)
        if scene is None:
            scene = build_scene(self._layout(seed))
            if len(self._scenes) >= self.max_size:
                self._scenes.pop(next(iter(self._scenes)))
            self._scenes[seed] = scene
        return scene

    def _layout(self, seed: int) -> Layout:
        # some seeds have no arrangement that fits; derived seeds keep the mapping deterministic
        last: VexmError | None = None
        for k in range(LAYOUT_TRIES):
            try:
                return make_layout(seed if k == 0 else seed * 104729 + 7 * k + 1, description=self._description)
            except VexmError as exc:
                last = exc
        raise VexmError(f"no lab layout could be made for seed {seed}: {last}")


def heading_to(x: float, y: float, tx: float, ty: float) -> float:
    return math.atan2(ty - y, tx - x)
