"""The seeded arrangement of the lab, computed from ``scenes/lab.yaml`` before anything is built.

A layout says where every prop, item, distractor, the person and the robot go, their
colours and the lighting. Given a planning problem's initial atoms it puts things where
the atoms say: ``(on hammer shelf)``, ``(inside spanner toolbox)``, ``(holding robot cup)``,
``(closeto robot table)``, ``(infront robot table)``, ``(clear toolbox)``; the fixed
relations among furniture (left, right, behind from the scene's viewpoint, under) are
checked and a draw that breaks them, or leaves no free spot for an item, is re-drawn by
:func:`make_layout`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import yaml

from vexm_bt import yamlfiles
from vexm_bt.atoms import Atom
from vexm_bt.errors import VexmError
from vexm_bt.planning.vocabulary import LANDMARK_TYPES, lab
from vexm_bt.robot.lab_map import panel_grid
from vexm_bt.robot.spatial import behind, left_of, under, view_of
from vexm_bt.sim import props
from vexm_bt.sim.geometry import Rect, rect_overlap, wrap
from vexm_bt.sim.props import PropSpec
from vexm_bt.sim.robot import HALF_LENGTH, HALF_WIDTH
from vexm_bt.sim.shapes import Part, parts_extent

DEFAULT_SCENE = Path(__file__).resolve().parents[2] / "scenes" / "lab.yaml"

KINDS = {name: kind for kind in LANDMARK_TYPES for name in lab().of_type(kind)} | {"person": "human"}  # prop -> its domain type
_SIDES = {"-y": (0.0, -1.0), "+y": (0.0, 1.0), "+x": (1.0, 0.0), "-x": (-1.0, 0.0)}
LID_SAMPLE_STEP = 0.03  # m between the points sampled on a lid's or door's panel


@dataclasses.dataclass
class Support:
    """A horizontal surface things rest on: a rectangle at a height."""

    rect: Rect
    z: float


@dataclasses.dataclass
class Prop:
    """A landmark placed in the room, with the geometry the simulator reasons with."""

    name: str
    kind: str
    spec: PropSpec
    x: float
    y: float
    yaw: float
    standoff: float = 0.55
    side: str = "-y"  # the side the robot approaches from, in the prop's frame
    body: int = -1  # set when the scene is built

    @property
    def rect(self) -> Rect:
        return Rect(self.x, self.y, *self.spec.half, self.yaw)

    def point(self, lx: float, ly: float, z: float = 0.0) -> np.ndarray:
        x, y = self.rect.to_world(lx, ly)
        return np.array([x, y, z])

    def _supports(self, rows) -> list[Support]:
        out = []
        for lx, ly, hx, hy, z in rows:
            x, y = self.rect.to_world(lx, ly)
            out.append(Support(Rect(x, y, hx, hy, self.yaw), z))
        return out

    def supports(self) -> list[Support]:
        return self._supports(self.spec.supports)

    def zones(self) -> list[Support]:
        return self._supports(self.spec.zones or self.spec.supports)

    def inner(self) -> tuple[Rect, float, float] | None:
        if self.spec.inner is None:
            return None
        lx, ly, hx, hy, z0, z1 = self.spec.inner
        x, y = self.rect.to_world(lx, ly)
        return Rect(x, y, hx, hy, self.yaw), z0, z1

    def approach_pose(self) -> tuple[float, float, float]:
        """Where the robot stands to work at this prop, facing it."""
        sx, sy = _SIDES[self.side]
        hx, hy = self.spec.half
        lx, ly = sx * (hx + self.standoff), sy * (hy + self.standoff)
        x, y = self.rect.to_world(lx, ly)
        return x, y, wrap(self.yaw + math.atan2(-sy, -sx))

    def look_point(self) -> np.ndarray:
        return self.point(*self.spec.look)

    def lid_corners(self, fraction: float) -> tuple[np.ndarray, float]:
        """The four corners (world points, in grid order) of the mid-plane of the lid's (or door's) panel when it is
        ``fraction`` open (0 closed, 1 fully), and the panel's half thickness; (empty, 0) for a prop without one.
        The panel is the moving link's largest box (a handle is smaller)."""
        if self.spec.joint is None:
            return np.zeros((0, 3)), 0.0
        link = self.spec.links[self.spec.joint]
        panel = max((p for p in link.parts if p.shape == "box"), key=lambda p: sorted(p.size)[1] * sorted(p.size)[2])
        thin = int(np.argmin(panel.size))
        wide = [k for k in range(3) if k != thin]
        local = np.zeros((4, 3))
        for row, (sa, sb) in enumerate(((-1, -1), (-1, 1), (1, -1), (1, 1))):
            local[row, wide[0]], local[row, wide[1]] = sa * panel.size[wide[0]], sb * panel.size[wide[1]]
        local += np.asarray(panel.pos)  # the panel's parts are unrotated boxes in the link's frame
        hinged = np.asarray(link.pos) + local @ _rotation(np.asarray(link.axis, float), fraction * self.spec.open_angle).T
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        world = np.stack([self.x + c * hinged[:, 0] - s * hinged[:, 1], self.y + s * hinged[:, 0] + c * hinged[:, 1], hinged[:, 2]], axis=1)
        return world, float(panel.size[thin])

    def lid_samples(self, fraction: float, step: float = LID_SAMPLE_STEP) -> tuple[np.ndarray, float]:
        """Points about ``step`` apart on that mid-plane (see :meth:`lid_corners`) and the half thickness."""
        corners, half = self.lid_corners(fraction)
        return (panel_grid(corners, step) if len(corners) else corners), half


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """The rotation matrix of ``angle`` about the unit ``axis`` (Rodrigues)."""
    k = axis / np.linalg.norm(axis)
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * cross + (1 - math.cos(angle)) * cross @ cross


@dataclasses.dataclass
class ItemPlan:
    """Where an item (or a distractor) starts: on/inside a prop, on the floor, or in a hand."""

    name: str
    cls: str
    parts: list[Part]
    where: str  # a prop name, "floor", "robot" or "person"
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    yaw: float = 0.0
    mass: float = 0.3

    def footprint(self, x: float | None = None, y: float | None = None, yaw: float | None = None) -> Rect:
        x0, y0, _, x1, y1, _ = parts_extent(self.parts)
        yaw = self.yaw if yaw is None else yaw
        c, s = math.cos(yaw), math.sin(yaw)
        ox, oy = (x0 + x1) / 2, (y0 + y1) / 2
        bx, by = (self.x if x is None else x), (self.y if y is None else y)
        return Rect(bx + c * ox - s * oy, by + s * ox + c * oy, (x1 - x0) / 2, (y1 - y0) / 2, yaw)


@dataclasses.dataclass
class Layout:
    """Everything a scene is built from."""

    seed: int
    room: dict
    props: dict[str, Prop]
    person_places: list[tuple[float, float, float]]
    person_place: int
    items: dict[str, ItemPlan]
    distractors: list[ItemPlan]
    robot: tuple[float, float, float]
    lighting: dict
    robot_config: dict
    viewpoint: tuple[float, float, float] = (0.0, 0.0, 0.0)  # whence left, right and behind are judged: x, y, heading
    open: set[str] = dataclasses.field(default_factory=set)
    look_at: list[str] = dataclasses.field(default_factory=list)  # things the head starts pointed at
    arm_to_hand: bool = False  # the robot's hand starts at the person's hand

    @property
    def room_rect(self) -> Rect:
        w, d = self.room["size"]
        return Rect(0.0, 0.0, w / 2, d / 2, 0.0)

    def landmarks(self) -> dict[str, Prop]:
        return {k: v for k, v in self.props.items() if v.kind != "human"}


def load_description(path: Path | str | None = None) -> dict:
    """Read the scene description (``scenes/lab.yaml`` by default)."""
    path = Path(path) if path else DEFAULT_SCENE
    try:
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh)
    except FileNotFoundError:
        raise VexmError(f"scene description {path} not found", fix="pass the path of a scene YAML such as scenes/lab.yaml") from None
    except yaml.YAMLError as exc:
        problem, line = yamlfiles.describe_error(exc)
        raise VexmError(f"scene description is not valid YAML: {problem}", source=str(path), line=line) from None
    for key in ("room", "door", "furniture", "person", "robot", "items"):
        if key not in (data or {}):
            raise VexmError(f"scene description lacks the '{key}' section", source=str(path))
    return data


# ------------------------------------------------------------------ random draws


def _colour(rng: np.random.Generator, spec, jitter: float) -> tuple[float, float, float, float]:
    choices = spec if isinstance(spec[0], (list, tuple)) else [spec]
    base = np.array(choices[int(rng.integers(len(choices)))], dtype=float)
    rgb = np.clip(base + rng.uniform(-jitter, jitter, 3), 0.0, 1.0)
    return (*map(float, rgb), 1.0)


def _colours(rng, specs: dict, jitter: float) -> dict:
    return {k: _colour(rng, v, jitter) for k, v in specs.items()}


def _jitter(rng, base: Iterable[float], jitter: Iterable[float]) -> tuple[float, float, float]:
    x, y, yaw_deg = base
    jx, jy, jyaw = jitter
    return (x + rng.uniform(-jx, jx), y + rng.uniform(-jy, jy), math.radians(yaw_deg + rng.uniform(-jyaw, jyaw)))


# ------------------------------------------------------------------ the arrangement


def _props(rng, desc: dict) -> dict[str, Prop]:
    cj = desc.get("colour_jitter", 0.04)
    out: dict[str, Prop] = {}
    nominal: dict[str, tuple[float, float]] = {}
    for name, d in desc["furniture"].items():
        if name not in props.FURNITURE:
            raise VexmError(f"unknown furniture '{name}'", source="scenes/lab.yaml", fix=f"use one of {', '.join(sorted(props.FURNITURE))}")
        x, y, yaw = _jitter(rng, (*d["pos"], d.get("yaw", 0)), d.get("jitter", (0, 0, 0)))
        follow = d.get("follow")
        if follow:
            leader = out[follow["prop"]]
            lx0, ly0 = nominal[follow["prop"]]
            if "x" in follow["axes"]:
                x += leader.x - lx0
            if "y" in follow["axes"]:
                y += leader.y - ly0
        nominal[name] = tuple(d["pos"])
        spec = props.FURNITURE[name](_colours(rng, d["colours"], cj))
        out[name] = Prop(name, KINDS[name], spec, x, y, yaw, d.get("standoff", 0.55), d.get("approach_side", "-y"))
    dd = desc["door"]
    w, depth = desc["room"]["size"]
    out["door"] = Prop("door", "fixture", props.door(_colours(rng, dd["colours"], cj), dd.get("width", 0.9)),
                       float(dd["x"]), -depth / 2, math.pi, dd.get("standoff", 0.6))
    floor_spec = PropSpec([], half=(w / 2, depth / 2), supports=[(0, 0, w / 2, depth / 2, 0.0)], look=(0, 0, 0))
    out["floor"] = Prop("floor", "surface", floor_spec, 0.0, 0.0, 0.0, 0.0)
    return out


def _person(rng, desc: dict, place: int) -> tuple[Prop, list[tuple[float, float, float]]]:
    pd = desc["person"]
    places = [_jitter(rng, p, pd.get("jitter", (0, 0, 0))) for p in pd["places"]]
    spec = props.person(_colours(rng, pd["colours"], desc.get("colour_jitter", 0.04)))
    x, y, yaw = places[place]
    return Prop("person", "human", spec, x, y, person_yaw(yaw), pd.get("standoff", 0.69)), places


def person_yaw(facing: float) -> float:
    """The prop yaw of a person who faces ``facing`` (radians): a prop's front is its local -y."""
    return wrap(facing + math.pi / 2)


def _item_yaw(rng, cls: str, zone: Rect) -> float:
    # long tools lie roughly along the zone's long side, so they fit on shelves
    base = zone.yaw if zone.hx >= zone.hy else zone.yaw + math.pi / 2
    if cls in ("hammer", "screwdriver", "spanner") or cls.startswith("book"):
        return wrap(base + rng.uniform(-0.35, 0.35) + (math.pi if rng.random() < 0.5 else 0.0))
    return float(rng.uniform(-math.pi, math.pi))


def _place_on(rng, plan: ItemPlan, zones: list[Support], taken: list[Rect], avoid: list[Rect], tries: int = 300) -> bool:
    """Put an item at a free spot of one of the zones; False if none was found.

    Tall things go to the back half of a zone and flat ones to the front, at first, so
    that bottles do not hide tools from a robot standing in front.
    """
    tall = parts_extent(plan.parts)[5] > 0.12
    for k in range(tries):
        zone = zones[int(rng.integers(len(zones)))]
        yaw = _item_yaw(rng, plan.cls, zone.rect)
        lx = rng.uniform(-zone.rect.hx, zone.rect.hx)
        ly = rng.uniform(0.0, zone.rect.hy) * (1 if tall else -1) if k < tries // 2 else rng.uniform(-zone.rect.hy, zone.rect.hy)
        x, y = zone.rect.to_world(lx, ly)
        fp = plan.footprint(x, y, yaw)
        if not zone.rect.encloses(fp):
            # pull it to the zone's centre line, where long things still fit
            x, y = zone.rect.to_world(lx * 0.3, 0.0)
            fp = plan.footprint(x, y, yaw)
            if not zone.rect.grown(0.03).encloses(fp):
                continue
        grown = fp.grown(0.015)
        if any(rect_overlap(grown, t) for t in taken) or any(rect_overlap(grown, a) for a in avoid):
            continue
        plan.x, plan.y, plan.z, plan.yaw = float(x), float(y), zone.z + 0.001, float(yaw)
        taken.append(fp)
        return True
    return False


def _floor_zones(desc: dict) -> list[Support]:
    out = []
    for x0, y0, x1, y1 in desc.get("placement", {}).get("floor", []):
        out.append(Support(Rect((x0 + x1) / 2, (y0 + y1) / 2, abs(x1 - x0) / 2, abs(y1 - y0) / 2, 0.0), 0.0))
    return out


def _where_zones(where: str, props_: dict[str, Prop], desc: dict) -> list[Support]:
    if where == "floor":
        return _floor_zones(desc)
    return props_[where].zones()


def _by_predicate(atoms: Iterable[Atom] | None) -> dict[str, list[tuple[str, ...]]]:
    out: dict[str, list[tuple[str, ...]]] = {}
    for atom in atoms or ():
        out.setdefault(atom.predicate, []).append(atom.args)
    return out


def _robot_pose(rng, desc: dict, props_: dict[str, Prop], init: dict) -> tuple[float, float, float]:
    close = [b for a, b in init.get("closeto", []) if a == "robot" and b in props_ and b != "floor"]
    facing = [b for a, b in init.get("infront", []) if a == "robot" and b in props_]
    start = desc["robot"]["start"]
    if not close or close[0] == "door" and "door" not in facing:
        x, y, yaw = _jitter(rng, (*start["pos"], start.get("yaw", 90)), start.get("jitter", (0, 0, 0)))
    else:
        x, y, yaw = props_[close[0]].approach_pose()
        x, y, yaw = x + rng.uniform(-0.04, 0.04), y + rng.uniform(-0.04, 0.04), yaw + rng.uniform(-0.05, 0.05)
        if close[0] not in facing:
            yaw = wrap(yaw + math.pi * 0.6)  # near it but not facing it
    if facing and facing[0] != (close[0] if close else None):
        t = props_[facing[0]]
        yaw = math.atan2(t.y - y, t.x - x)
    return float(x), float(y), float(yaw)


def _viewpoint(desc: dict) -> tuple[float, float, float]:
    vp = desc.get("viewpoint") or {"pos": desc["robot"]["start"]["pos"], "yaw": desc["robot"]["start"].get("yaw", 90)}
    return float(vp["pos"][0]), float(vp["pos"][1]), math.radians(vp.get("yaw", 90))


def fixed_relations_unmet(layout: Layout, init: dict) -> list[str]:
    """The left/right/behind/under atoms among props that this layout breaks."""
    vx, vy, heading = layout.viewpoint
    unmet = []
    for pred in ("left", "right", "behind", "under"):
        for args in init.get(pred, []):
            if len(args) != 2 or not all(a in layout.props and a != "floor" for a in args):
                continue  # relations about items are checked on the built scene
            a, b = (layout.props[n] for n in args)
            if pred == "under":
                ok = under(a.rect, a.spec.height / 2, b.rect, b.spec.height)
            else:
                va, vb = view_of(a.rect, vx, vy, heading), view_of(b.rect, vx, vy, heading)
                if va is None or vb is None:
                    ok = False
                elif pred == "behind":
                    ok = behind(va, vb)
                else:
                    ok = left_of(va, vb) if pred == "left" else left_of(vb, va)
            if not ok:
                unmet.append(f"({pred} {' '.join(args)})")
    return unmet


def _arrange(seed: int, desc: dict, init: dict) -> Layout:
    rng = np.random.default_rng(seed)
    props_ = _props(rng, desc)
    # the person: where the atoms need them is not said by the lab's problems, so a seed picks a place
    place = int(rng.integers(len(desc["person"]["places"])))
    person, places = _person(rng, desc, place)
    props_["person"] = person
    robot = _robot_pose(rng, desc, props_, init)

    cj = desc.get("colour_jitter", 0.04)
    items: dict[str, ItemPlan] = {}
    where: dict[str, str] = {}
    for a, b in init.get("on", []):
        where[a] = b
    for a, b in init.get("inside", []):
        where[a] = b
    for a, b in init.get("holding", []):
        where[b] = a
    weights = desc.get("placement", {}).get("weights", {"table": 0.5, "shelf": 0.5})
    names, probs = list(weights), np.array(list(weights.values()), dtype=float)
    for cls, colours in desc["items"].items():
        if cls not in props.ITEMS:
            raise VexmError(f"unknown item '{cls}'", source="scenes/lab.yaml", fix=f"use one of {', '.join(props.ITEMS)}")
        w = where.get(cls) or names[int(rng.choice(len(names), p=probs / probs.sum()))]
        if w not in props_ and w not in ("robot", "person"):
            raise VexmError(f"initial atoms put {cls} on or in '{w}', which the lab does not have",
                            fix=f"use one of {', '.join(sorted(props_))}")
        items[cls] = ItemPlan(cls, cls, props.ITEMS[cls](_colours(rng, colours, cj)), w, mass=props.ITEM_MASS[cls])

    # keep items off the robot's paths: its start and the places it stands at
    stands = [Rect(*p.approach_pose()[:2], HALF_LENGTH + 0.1, HALF_WIDTH + 0.1, p.approach_pose()[2])
              for n, p in props_.items() if n != "floor"]
    stands.append(Rect(robot[0], robot[1], HALF_LENGTH + 0.15, HALF_WIDTH + 0.15, robot[2]))
    furniture = [p.rect.grown(0.05) for n, p in props_.items() if n != "floor"]
    taken: list[Rect] = []
    # big things first: small ones fit in the gaps they leave
    for plan in sorted(items.values(), key=lambda q: -q.footprint(0, 0, 0).area):
        if plan.where in ("robot", "person"):
            continue
        avoid = stands + furniture if plan.where == "floor" else []
        if not _place_on(rng, plan, _where_zones(plan.where, props_, desc), taken, avoid):
            raise _Crowded(f"({'inside' if KINDS.get(plan.where) == 'container' else 'on'} {plan.name} {plan.where})")

    distractors = []
    dd = desc.get("distractors", {})
    if dd:
        lo, hi = dd.get("count", (0, 0))
        places_w = dd.get("places", {"table": 1.0})
        pn, pp = list(places_w), np.array(list(places_w.values()), dtype=float)
        for k in range(int(rng.integers(lo, hi + 1))):
            kind = dd["kinds"][int(rng.integers(len(dd["kinds"])))]
            size = float(rng.uniform(*dd.get("size", (0.03, 0.05))))
            rgba = _colour(rng, [float(v) for v in rng.uniform(0.05, 0.95, 3)], 0.0)
            plan = ItemPlan(f"distractor{k}", kind, props.distractor(kind, rgba, size), pn[int(rng.choice(len(pn), p=pp / pp.sum()))], mass=0.1)
            avoid = stands + furniture if plan.where == "floor" else []
            if _place_on(rng, plan, _where_zones(plan.where, props_, desc), taken, avoid):
                distractors.append(plan)

    li = desc.get("lighting", {})
    az, el = math.radians(rng.uniform(*li.get("azimuth", (0, 360)))), math.radians(rng.uniform(*li.get("elevation", (45, 70))))
    lighting = {
        "lightDirection": [math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)],
        "lightColor": [float(v) for v in np.clip(1.0 - rng.uniform(0, li.get("colour_jitter", 0.0), 3), 0, 1)],
        "lightAmbientCoeff": float(rng.uniform(*li.get("ambient", (0.6, 0.6)))),
        "lightDiffuseCoeff": float(rng.uniform(*li.get("diffuse", (0.35, 0.35)))),
        "lightSpecularCoeff": float(rng.uniform(*li.get("specular", (0.05, 0.05)))),
    }
    room = dict(desc["room"])
    room["colours"] = _colours(rng, desc["room"]["colours"], cj)

    opened = {b for (b,) in init.get("clear", []) if b in ("toolbox", "door")}
    look_at = [b for a, b in init.get("found", []) if a == "robot"]
    arm_to_hand = ("robothand", "hand") in init.get("closeto", []) or ("hand", "robothand") in init.get("closeto", [])
    return Layout(seed, room, props_, places, place, items, distractors, robot, lighting, dict(desc["robot"]),
                  _viewpoint(desc), opened, look_at, arm_to_hand)


class _Crowded(Exception):
    """No free spot for an item in this draw: another draw may find one."""


def make_layout(seed: int, init_atoms: Iterable[Atom] | None = None, description: dict | None = None, tries: int = 25) -> Layout:
    """A layout for ``seed`` that satisfies the initial atoms' fixed relations, re-drawing if it must."""
    desc = description or load_description()
    init = _by_predicate(init_atoms)
    unmet: list[str] = []
    for k in range(tries):
        try:
            layout = _arrange(seed * 7919 + k if k else seed, desc, init)
        except _Crowded as exc:
            unmet = [f"{exc} (no free spot)"]
            continue
        unmet = fixed_relations_unmet(layout, init)
        if not unmet:
            layout.seed = seed
            return layout
    raise VexmError(f"no arrangement of the lab satisfies {', '.join(unmet)} (seed {seed}, {tries} tries)",
                    fix="change the relation in the problem's :init or the furniture in scenes/lab.yaml")
