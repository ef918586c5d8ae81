"""What the lab's things look like: furniture, tools and bottles, the person, as primitive parts.

Every prop is described in its own frame: x along its width, y along its depth with the
front (the side a robot approaches) towards -y, z up from the floor. Items are described
in their resting pose with the origin at the bottom centre, so placing one on a surface at
height z puts its origin at z. Colours come from ``scenes/lab.yaml``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

from vexm_bt.sim.shapes import LinkSpec, Part, box, cyl, sphere

HALF_PI = math.pi / 2
Colours = dict[str, Sequence[float]]


@dataclasses.dataclass
class PropSpec:
    """Parts plus the geometry the simulator reasons with (all in the prop's frame)."""

    base: list[Part]
    links: list[LinkSpec] = dataclasses.field(default_factory=list)
    half: tuple[float, float] = (0.2, 0.2)  # footprint half sizes
    height: float = 0.0
    supports: list[tuple[float, float, float, float, float]] = dataclasses.field(default_factory=list)  # (x, y, hx, hy, z)
    inner: tuple[float, float, float, float, float, float] | None = None  # container inside (x, y, hx, hy, z0, z1)
    zones: list[tuple[float, float, float, float, float]] = dataclasses.field(default_factory=list)  # where items are put; supports if empty
    look: tuple[float, float, float] = (0.0, 0.0, 0.5)  # where the robot looks to see it
    joint: int | None = None  # the lid or door link
    open_angle: float = 0.0


# ------------------------------------------------------------------ furniture


def table(c: Colours, width: float = 1.2, depth: float = 0.7, height: float = 0.75) -> PropSpec:
    hx, hy = width / 2, depth / 2
    parts = [box((hx, hy, 0.02), (0, 0, height - 0.02), c["top"])]
    parts += [box((0.025, 0.025, (height - 0.04) / 2), (sx * (hx - 0.05), sy * (hy - 0.05), (height - 0.04) / 2), c["legs"])
              for sx in (-1, 1) for sy in (-1, 1)]
    # items go in the front band: the arm reaches it from the approach pose
    zone = (0, -hy + 0.225, hx - 0.15, 0.175, height)
    return PropSpec(parts, half=(hx, hy), height=height, supports=[(0, 0, hx - 0.01, hy - 0.01, height)], zones=[zone],
                    look=(0, -0.15, height))


SHELF_BOARDS = (0.045, 0.465, 0.865, 1.265)  # board top heights; the top panel is above the last gap


def shelf(c: Colours, width: float = 0.9, depth: float = 0.4, height: float = 1.6) -> PropSpec:
    hx, hy = width / 2, depth / 2
    parts = [box((0.015, hy, height / 2), (sx * (hx - 0.015), 0, height / 2), c["frame"]) for sx in (-1, 1)]
    parts.append(box((hx, 0.01, height / 2), (0, hy - 0.01, height / 2), c["back"]))
    parts += [box((hx - 0.03, hy - 0.02, 0.015), (0, -0.01, z - 0.015), c["boards"]) for z in SHELF_BOARDS]
    parts.append(box((hx, hy, 0.015), (0, 0, height - 0.015), c["frame"]))
    # items stand on the two middle boards: the ones the arm reaches
    supports = [(0, -0.01, hx - 0.03, hy - 0.02, z) for z in SHELF_BOARDS[1:3]]
    zones = [(0, -hy + 0.17, hx - 0.08, 0.13, z) for z in SHELF_BOARDS[1:3]]
    return PropSpec(parts, half=(hx, hy), height=height, supports=supports, zones=zones, look=(0, -0.1, 0.68))


def toolbox(c: Colours, width: float = 0.5, depth: float = 0.3, height: float = 0.22) -> PropSpec:
    hx, hy, t = width / 2, depth / 2, 0.01
    wall_h = (height - 2 * t) / 2
    parts = [box((hx, hy, t), (0, 0, t), c["body"]),
             box((hx, t, wall_h), (0, -hy + t, 2 * t + wall_h), c["body"]),
             box((hx, t, wall_h), (0, hy - t, 2 * t + wall_h), c["body"]),
             box((t, hy - 2 * t, wall_h), (-hx + t, 0, 2 * t + wall_h), c["body"]),
             box((t, hy - 2 * t, wall_h), (hx - t, 0, 2 * t + wall_h), c["body"])]
    lid = LinkSpec("lid", -1, [box((hx, hy, t), (0, -hy, t), c["lid"]), box((0.06, 0.012, 0.015), (0, -2 * hy + 0.02, 2 * t + 0.015), c["handle"])],
                   pos=(0, hy, height), axis=(-1, 0, 0))  # hinge at the back: positive opens upwards
    inner = (0, 0, hx - 2 * t, hy - 2 * t, 2 * t, height)
    zone = (0, 0, hx - 0.04, hy - 0.04, 2 * t)
    return PropSpec(parts, [lid], half=(hx, hy), height=height, supports=[], inner=inner, zones=[zone], look=(0, 0, 0.08),
                    joint=0, open_angle=math.radians(110))


def chair(c: Colours, seat: float = 0.44, height: float = 0.45) -> PropSpec:
    h = seat / 2
    parts = [box((h, h, 0.02), (0, 0, height), c["seat"])]
    parts += [box((0.015, 0.015, (height - 0.02) / 2), (sx * (h - 0.02), sy * (h - 0.02), (height - 0.02) / 2), c["legs"])
              for sx in (-1, 1) for sy in (-1, 1)]
    parts.append(box((h, 0.015, 0.2), (0, h - 0.015, height + 0.22), c["seat"]))
    return PropSpec(parts, half=(h, h), height=height + 0.42, supports=[(0, -0.02, h - 0.04, h - 0.06, height + 0.02)],
                    look=(0, 0, height))


def tvmonitor(c: Colours, width: float = 1.0) -> PropSpec:
    parts = [box((0.45, 0.2, 0.25), (0, 0, 0.25), c["cabinet"]),
             box((0.05, 0.04, 0.05), (0, 0.05, 0.55), c["frame"]),
             box((width / 2, 0.03, 0.3), (0, 0.05, 0.9), c["frame"]),
             box((width / 2 - 0.03, 0.005, 0.27), (0, 0.018, 0.9), c["screen"], collide=False)]
    return PropSpec(parts, half=(0.5, 0.2), height=1.2, look=(0, 0, 0.9))


def door(c: Colours, width: float = 0.9, height: float = 2.0) -> PropSpec:
    # the base is the lintel; the panel swings out of the room (towards +y) about its hinge side
    hw = width / 2
    base = [box((hw + 0.05, 0.06, 0.05), (0, 0, height + 0.05), c["frame"])]
    panel = LinkSpec("panel", -1, [box((hw - 0.01, 0.02, height / 2 - 0.01), (hw, 0, height / 2), c["panel"]),
                                   box((0.012, 0.04, 0.012), (2 * hw - 0.08, -0.03, 1.0), c["handle"])],
                     pos=(-hw, 0, 0), axis=(0, 0, 1))
    return PropSpec(base, [panel], half=(hw, 0.05), height=height, look=(0, 0, 1.0), joint=0, open_angle=math.radians(90))


# ------------------------------------------------------------------ the person

PERSON_HAND_LINK = 5  # the right hand: the one that takes things
PERSON_LEFT_HAND_LINK = 2


def person(c: Colours) -> PropSpec:
    """A standing person facing -y; arms are shoulder + elbow chains ending in hands."""
    base = [box((0.07, 0.08, 0.41), (sx * 0.1, 0, 0.43), c["trousers"]) for sx in (-1, 1)]
    base += [box((0.06, 0.12, 0.025), (sx * 0.1, -0.03, 0.025), c["shoes"]) for sx in (-1, 1)]
    base += [box((0.19, 0.12, 0.3), (0, 0, 1.15), c["shirt"]),
             cyl(0.05, 0.1, (0, 0, 1.5), c["skin"]),
             sphere(0.11, (0, 0, 1.62), c["skin"]),
             sphere(0.105, (0, 0.025, 1.66), c["hair"], collide=False)]
    links = []
    for side, sx in (("l", 1), ("r", -1)):
        first = len(links)
        links += [LinkSpec(f"{side}_upper", -1, [cyl(0.045, 0.3, (0, 0, -0.15), c["shirt"])], pos=(sx * 0.24, 0, 1.42), axis=(-1, 0, 0)),
                  LinkSpec(f"{side}_fore", first, [cyl(0.037, 0.27, (0, 0, -0.135), c["skin"])], pos=(0, 0, -0.3), axis=(-1, 0, 0)),
                  LinkSpec(f"{side}_hand", first + 1, [box((0.035, 0.02, 0.05), (0, 0, -0.05), c["skin"])], joint="fixed", pos=(0, 0, -0.27))]
    return PropSpec(base, links, half=(0.26, 0.16), height=1.75, look=(0, 0, 1.2))


# arm poses (shoulder, elbow) in radians forward: the left arm hangs, the right one offers its hand
PERSON_ARMS = {"l": (0.05, 0.1), "r": (0.35, 1.15)}


# ------------------------------------------------------------------ items


def spraybottle(c: Colours) -> list[Part]:
    return [cyl(0.035, 0.16, (0, 0, 0.08), c["body"]),
            cyl(0.028, 0.03, (0, 0, 0.175), c["body"]),
            cyl(0.012, 0.03, (0, 0, 0.205), c["head"]),
            box((0.018, 0.032, 0.02), (0, -0.012, 0.238), c["head"]),
            box((0.006, 0.012, 0.006), (0, -0.05, 0.245), c["nozzle"]),
            box((0.005, 0.007, 0.022), (0, -0.034, 0.205), c["nozzle"])]


def screwdriver(c: Colours) -> list[Part]:
    return [cyl(0.017, 0.1, (-0.05, 0, 0.017), c["handle"], rpy=(0, HALF_PI, 0)),
            cyl(0.018, 0.015, (-0.095, 0, 0.018), c["grip"], rpy=(0, HALF_PI, 0)),
            cyl(0.0045, 0.11, (0.055, 0, 0.017), c["shaft"], rpy=(0, HALF_PI, 0))]


def hammer(c: Colours) -> list[Part]:
    return [box((0.14, 0.013, 0.012), (-0.01, 0, 0.022), c["handle"]),
            box((0.05, 0.016, 0.016), (-0.11, 0, 0.022), c["grip"]),
            box((0.022, 0.06, 0.022), (0.14, 0, 0.022), c["head"])]


def cup(c: Colours) -> list[Part]:
    return [cyl(0.04, 0.095, (0, 0, 0.0475), c["body"]),
            cyl(0.034, 0.003, (0, 0, 0.094), c["inside"], collide=False),
            box((0.007, 0.008, 0.03), (0.05, 0, 0.05), c["body"]),
            box((0.01, 0.008, 0.005), (0.043, 0, 0.078), c["body"]),
            box((0.01, 0.008, 0.005), (0.043, 0, 0.022), c["body"])]


def bottle(c: Colours) -> list[Part]:
    return [cyl(0.036, 0.17, (0, 0, 0.085), c["body"]),
            cyl(0.0365, 0.07, (0, 0, 0.09), c["label"], collide=False),
            cyl(0.025, 0.03, (0, 0, 0.185), c["body"]),
            cyl(0.013, 0.04, (0, 0, 0.22), c["body"]),
            cyl(0.015, 0.02, (0, 0, 0.25), c["cap"])]


def spanner(c: Colours) -> list[Part]:
    t = 0.005
    return [box((0.08, 0.013, t), (0, 0, t), c["metal"]),
            cyl(0.022, 2 * t, (-0.095, 0, t), c["metal"]),
            cyl(0.01, 2 * t + 0.001, (-0.095, 0, t), c["hole"], collide=False),
            box((0.007, 0.022, t), (0.085, 0, t), c["metal"]),
            box((0.014, 0.007, t), (0.104, 0.016, t), c["metal"]),
            box((0.014, 0.007, t), (0.104, -0.016, t), c["metal"])]


ITEMS: dict[str, Callable[[Colours], list[Part]]] = {
    "spraybottle": spraybottle, "screwdriver": screwdriver, "hammer": hammer,
    "cup": cup, "bottle": bottle, "spanner": spanner,
}

ITEM_MASS = {"spraybottle": 0.4, "screwdriver": 0.15, "hammer": 0.5, "cup": 0.25, "bottle": 0.5, "spanner": 0.2}


def distractor(kind: str, rgba: Sequence[float], size: float) -> list[Part]:
    """Things the language does not name: they occlude and clutter, nothing more."""
    if kind == "ball":
        return [sphere(size, (0, 0, size), rgba)]
    if kind == "can":
        return [cyl(size * 0.6, size * 2.2, (0, 0, size * 1.1), rgba)]
    if kind == "book":
        return [box((size * 1.5, size, size * 0.3), (0, 0, size * 0.3), rgba)]
    return [box((size, size, size), (0, 0, size), rgba)]


FURNITURE: dict[str, Callable[..., PropSpec]] = {
    "table": table, "shelf": shelf, "toolbox": toolbox, "chair": chair, "tvmonitor": tvmonitor, "door": door,
}
