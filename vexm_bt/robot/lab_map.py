"""The lab's map: where the landmarks are, where the robot works at each, where the person waits.

A robot YAML file names it (``map: lab_map.yaml``, relative to the robot file). World frame =
the base's odometry frame (metres, radians; yaw counter-clockwise from +x). The file (YAML or
JSON)::

    robot_start: [x, y, yaw]            # where the robot stands when a run starts
    walls: [[x0, y0, x1, y1], ...]      # optional: the room's walls, their faces as segments (relocalisation reads them)
    landmarks:
      table:
        pose: [x, y, yaw]               # the footprint's centre and heading (its front is its local -y)
        half: [hx, hy]                  # footprint half sizes along its own x and y
        height: 0.75
        approach: [x, y, yaw]           # where the robot stands to work at it, facing it (null: the floor)
        look: [x, y, z]                 # where the head looks to see it
        supports: [{centre: [x, y], half: [hx, hy], yaw: a, z: h}]   # surfaces things rest on
        zones: [...]                    # where things are put (as supports; the supports when left out)
        inner: null                     # a container's inside: {centre, half, yaw, z0, z1}
        openable: false                 # a lid or a door the robot opens
        panel: null                     # its panel: {closed: 4 corners [x, y, z], open: 4 corners, half: thickness / 2}
    person: {pose: [x, y, facing], look: [x, y, z]}  # facing: the way they face; optional approach: [x, y, yaw]

Every error names the file and the line (:class:`~vexm_bt.errors.VexmError`).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from vexm_bt import textfiles, yamlfiles
from vexm_bt.errors import VexmError
from vexm_bt.robot.plane import Rect, wrap

PERSON_HALF = (0.26, 0.16)  # m: a standing person's footprint, when the map gives none
PERSON_STANDOFF = 0.69  # m from the person's front: the robot's centre ends 0.85 m from theirs


@dataclasses.dataclass(frozen=True)
class Region:
    """A horizontal rectangle at a height: a support (things rest on it) or a zone (things are put there)."""

    centre: tuple[float, float]
    half: tuple[float, float]
    yaw: float
    z: float

    @property
    def rect(self) -> Rect:
        return Rect(self.centre[0], self.centre[1], self.half[0], self.half[1], self.yaw)


@dataclasses.dataclass(frozen=True)
class Inner:
    """A container's inside: a rectangle between two heights."""

    centre: tuple[float, float]
    half: tuple[float, float]
    yaw: float
    z0: float
    z1: float

    @property
    def rect(self) -> Rect:
        return Rect(self.centre[0], self.centre[1], self.half[0], self.half[1], self.yaw)


@dataclasses.dataclass(frozen=True)
class Panel:
    """A lid's or door's panel: the four corners of its mid-plane closed and open (world points, in grid order:
    along its first side, then its second) and its half thickness."""

    closed: tuple[tuple[float, float, float], ...]
    open: tuple[tuple[float, float, float], ...]
    half: float

    def samples(self, opened: bool, step: float = 0.03) -> np.ndarray:
        """Points on the mid-plane, open or closed, about ``step`` apart (vexm_bt/robot/opening_read.py reads them)."""
        return panel_grid(self.open if opened else self.closed, step)


def panel_grid(corners, step: float) -> np.ndarray:
    """Points about ``step`` apart over a flat panel given by its four corners in grid order (along its first side,
    then its second), corners included: the map's panels here, the simulator's own (``Prop.lid_samples``) too."""
    c = np.asarray(corners, dtype=float)
    n_a = max(2, int(round(float(np.linalg.norm(c[2] - c[0])) / step)) + 1)
    n_b = max(2, int(round(float(np.linalg.norm(c[1] - c[0])) / step)) + 1)
    a, b = np.meshgrid(np.linspace(0.0, 1.0, n_a), np.linspace(0.0, 1.0, n_b), indexing="ij")
    a, b = a.ravel()[:, None], b.ravel()[:, None]
    return (1 - a) * (1 - b) * c[0] + (1 - a) * b * c[1] + a * (1 - b) * c[2] + a * b * c[3]


@dataclasses.dataclass(frozen=True)
class Landmark:
    name: str
    pose: tuple[float, float, float]
    half: tuple[float, float]
    height: float
    approach: tuple[float, float, float] | None
    look: tuple[float, float, float]
    supports: tuple[Region, ...] = ()
    zones: tuple[Region, ...] = ()
    inner: Inner | None = None
    openable: bool = False
    panel: Panel | None = None
    line: int | None = None

    @property
    def rect(self) -> Rect:
        return Rect(self.pose[0], self.pose[1], self.half[0], self.half[1], self.pose[2])

    def place_zones(self) -> tuple[Region, ...]:
        return self.zones or self.supports


@dataclasses.dataclass(frozen=True)
class PersonPlace:
    """Where the person is expected (the robot updates it when it sees them); ``pose``'s yaw is the way they face."""

    pose: tuple[float, float, float]
    look: tuple[float, float, float]
    approach: tuple[float, float, float] | None = None
    half: tuple[float, float] = PERSON_HALF

    @property
    def rect(self) -> Rect:
        """The footprint: ``half`` along the shoulders and front to back."""
        return Rect(self.pose[0], self.pose[1], self.half[0], self.half[1], wrap(self.pose[2] + math.pi / 2))

    def approach_pose(self) -> tuple[float, float, float]:
        """Where the robot stands to hand something over: in front of the person, facing them."""
        if self.approach is not None:
            return self.approach
        return person_approach(self.pose, self.half)


def person_approach(pose, half=PERSON_HALF, standoff: float = PERSON_STANDOFF) -> tuple[float, float, float]:
    """In front of a person at ``pose`` (x, y, the way they face), ``standoff`` off their front, facing them."""
    x, y, facing = pose
    d = half[1] + standoff
    return x + d * math.cos(facing), y + d * math.sin(facing), wrap(facing + math.pi)


@dataclasses.dataclass(frozen=True)
class LabMap:
    robot_start: tuple[float, float, float]
    landmarks: dict[str, Landmark]
    person: PersonPlace | None
    source: str = ""
    walls: tuple[tuple[float, float, float, float], ...] = ()

    def landmark(self, name: str) -> Landmark | None:
        return self.landmarks.get(name)

    @property
    def room(self) -> Rect | None:
        """The room's floor, when the map has a ``floor`` landmark."""
        floor = self.landmarks.get("floor")
        return floor.rect if floor is not None else None

    def obstacles(self) -> list[Rect]:
        """Footprints the base keeps clear of (every landmark but the floor and the door)."""
        return [lm.rect for n, lm in self.landmarks.items() if n not in ("floor", "door")]

    def support_under(self, x: float, y: float, z: float) -> tuple[str, float] | None:
        """The highest support under a point (at most its height): the landmark's name and the support's height."""
        best = None
        for name, lm in self.landmarks.items():
            for sup in lm.supports:
                if sup.rect.contains(x, y, 0.02) and sup.z <= z + 0.01 and (best is None or sup.z > best[1]):
                    best = (name, sup.z)
            if lm.inner is not None and lm.inner.rect.contains(x, y, 0.01) and lm.inner.z0 <= z + 0.01:
                if best is None or lm.inner.z0 > best[1]:
                    best = (name, lm.inner.z0)
        return best


# ---------------------------------------------------------------- loading


_LANDMARK_KEYS = {"pose": True, "half": True, "height": True, "approach": True, "look": True, "supports": False,
                  "zones": False, "inner": False, "openable": False, "panel": False, "kind": False}
_PERSON_KEYS = {"pose": True, "look": True, "approach": False, "half": False}
_TOP_KEYS = {"robot_start": True, "walls": False, "landmarks": True, "person": False}
_FIX = "see the map format in vexm_bt/robot/lab_map.py"


def load_map(path: str | Path) -> LabMap:
    """Read and check a map file; a VexmError naming the file and line on anything wrong."""
    path = Path(path)
    src = str(path)
    text = textfiles.read_text(path, "map file", missing_fix="check the robot file's 'map:' path (relative to the robot file)")
    try:
        root = yamlfiles.compose(text, src)
    except yaml.MarkedYAMLError as exc:
        problem, line = yamlfiles.describe_error(exc)
        raise VexmError(f"bad YAML: {problem}", source=src, line=line, fix="fix the syntax") from None
    if root is None:
        raise VexmError("the map file is empty", source=src, line=1, fix=_FIX)
    r = _Reader(src)
    top = r.mapping(root, "the map", _TOP_KEYS)
    start = r.numbers(top["robot_start"], "robot_start", 3)
    lms_node = top["landmarks"]
    landmarks: dict[str, Landmark] = {}
    for key, node in r.pairs(lms_node, "landmarks"):
        landmarks[key.value] = r.landmark(key.value, node, key)
    person = r.person(top["person"]) if "person" in top and not r.is_null(top["person"]) else None
    walls = r.walls(top["walls"]) if "walls" in top else ()
    return LabMap(tuple(start), landmarks, person, src, walls)


class _Reader:
    def __init__(self, src: str):
        self.src = src

    def fail(self, node: Node | None, message: str, fix: str = _FIX):
        raise VexmError(message, source=self.src, line=node.start_mark.line + 1 if node is not None else None, fix=fix)

    @staticmethod
    def is_null(node: Node) -> bool:
        return isinstance(node, ScalarNode) and node.tag == "tag:yaml.org,2002:null"

    def pairs(self, node: Node, where: str) -> list[tuple[ScalarNode, Node]]:
        if not isinstance(node, MappingNode):
            self.fail(node, f"{where} must be a mapping")
        seen: set[str] = set()
        for key, _ in node.value:
            if not isinstance(key, ScalarNode):
                self.fail(key, f"keys of {where} must be plain names")
            if key.value in seen:
                self.fail(key, f"duplicate key '{key.value}' in {where}", fix="keep one of them")
            seen.add(key.value)
        return list(node.value)

    def mapping(self, node: Node, where: str, keys: dict[str, bool], at: Node | None = None) -> dict[str, Node]:
        out = {}
        for key, value in self.pairs(node, where):
            if key.value not in keys:
                self.fail(key, f"unknown key '{key.value}' in {where}", fix=f"use one of {', '.join(keys)}")
            out[key.value] = value
        for name, required in keys.items():
            if required and name not in out:
                self.fail(at or node, f"{where} needs '{name}'", fix=f"add '{name}:' ({_FIX})")
        return out

    def number(self, node: Node, where: str) -> float:
        if isinstance(node, ScalarNode) and node.tag in ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float"):
            value = float(yaml.safe_load(node.value))
            if math.isfinite(value):
                return value
        self.fail(node, f"{where} must be a number, got {getattr(node, 'value', node)!r}")

    def numbers(self, node: Node, where: str, n: int) -> tuple[float, ...]:
        if not isinstance(node, SequenceNode) or len(node.value) != n:
            self.fail(node, f"{where} must be a list of {n} numbers", fix=f"write [{', '.join('0.0' for _ in range(n))}]")
        return tuple(self.number(v, f"{where}[{i}]") for i, v in enumerate(node.value))

    def half(self, node: Node, where: str) -> tuple[float, float]:
        hx, hy = self.numbers(node, where, 2)
        if hx <= 0 or hy <= 0:
            self.fail(node, f"{where} must be positive half sizes")
        return hx, hy

    def corners(self, node: Node, where: str) -> tuple[tuple[float, float, float], ...]:
        if not isinstance(node, SequenceNode) or len(node.value) != 4:
            self.fail(node, f"{where} must be a list of 4 corners [x, y, z]", fix="write [[x, y, z], [x, y, z], [x, y, z], [x, y, z]]")
        return tuple(self.numbers(v, f"{where}[{i}]", 3) for i, v in enumerate(node.value))

    def boolean(self, node: Node, where: str) -> bool:
        if isinstance(node, ScalarNode) and node.tag == "tag:yaml.org,2002:bool":
            return bool(yaml.safe_load(node.value))
        self.fail(node, f"{where} must be true or false")

    def region(self, node: Node, where: str) -> Region:
        m = self.mapping(node, where, {"centre": True, "half": True, "yaw": False, "z": True})
        yaw = self.number(m["yaw"], f"{where}.yaw") if "yaw" in m else 0.0
        return Region(self.numbers(m["centre"], f"{where}.centre", 2), self.half(m["half"], f"{where}.half"), yaw,
                      self.number(m["z"], f"{where}.z"))

    def regions(self, node: Node, where: str) -> tuple[Region, ...]:
        if self.is_null(node):
            return ()
        if not isinstance(node, SequenceNode):
            self.fail(node, f"{where} must be a list of {{centre, half, yaw, z}}")
        return tuple(self.region(v, f"{where}[{i}]") for i, v in enumerate(node.value))

    def landmark(self, name: str, node: Node, key: Node | None = None) -> Landmark:
        where = f"landmarks.{name}"
        m = self.mapping(node, where, _LANDMARK_KEYS, at=key)
        inner = None
        if "inner" in m and not self.is_null(m["inner"]):
            im = self.mapping(m["inner"], f"{where}.inner", {"centre": True, "half": True, "yaw": False, "z0": True, "z1": True})
            inner = Inner(self.numbers(im["centre"], f"{where}.inner.centre", 2), self.half(im["half"], f"{where}.inner.half"),
                          self.number(im["yaw"], f"{where}.inner.yaw") if "yaw" in im else 0.0,
                          self.number(im["z0"], f"{where}.inner.z0"), self.number(im["z1"], f"{where}.inner.z1"))
            if inner.z1 <= inner.z0:
                self.fail(m["inner"], f"{where}.inner needs z1 above z0")
        panel = None
        if "panel" in m and not self.is_null(m["panel"]):
            pm = self.mapping(m["panel"], f"{where}.panel", {"closed": True, "open": True, "half": True})
            closed, opened = (self.corners(pm[k], f"{where}.panel.{k}") for k in ("closed", "open"))
            panel = Panel(closed, opened, self.number(pm["half"], f"{where}.panel.half"))
        height = self.number(m["height"], f"{where}.height")
        if height < 0:
            self.fail(m["height"], f"{where}.height must not be negative")
        return Landmark(
            name=name,
            pose=self.numbers(m["pose"], f"{where}.pose", 3),
            half=self.half(m["half"], f"{where}.half"),
            height=height,
            approach=None if self.is_null(m["approach"]) else self.numbers(m["approach"], f"{where}.approach", 3),
            look=self.numbers(m["look"], f"{where}.look", 3),
            supports=self.regions(m["supports"], f"{where}.supports") if "supports" in m else (),
            zones=self.regions(m["zones"], f"{where}.zones") if "zones" in m else (),
            inner=inner,
            openable=self.boolean(m["openable"], f"{where}.openable") if "openable" in m else False,
            panel=panel,
            line=(key or node).start_mark.line + 1,
        )

    def walls(self, node: Node) -> tuple[tuple[float, float, float, float], ...]:
        if self.is_null(node):
            return ()
        if not isinstance(node, SequenceNode):
            self.fail(node, "walls must be a list of segments [x0, y0, x1, y1]", fix="write walls: [[x0, y0, x1, y1], ...]")
        out = tuple(self.numbers(v, f"walls[{i}]", 4) for i, v in enumerate(node.value))
        for i, (seg, v) in enumerate(zip(out, node.value)):
            if math.dist(seg[:2], seg[2:]) < 1e-6:
                self.fail(v, f"walls[{i}] has no length (its two ends are one point)", fix="give the wall's two ends")
        return out

    def person(self, node: Node) -> PersonPlace:
        m = self.mapping(node, "person", _PERSON_KEYS)
        return PersonPlace(
            pose=self.numbers(m["pose"], "person.pose", 3),
            look=self.numbers(m["look"], "person.look", 3),
            approach=self.numbers(m["approach"], "person.approach", 3) if "approach" in m else None,
            half=self.half(m["half"], "person.half") if "half" in m else PERSON_HALF,
        )
