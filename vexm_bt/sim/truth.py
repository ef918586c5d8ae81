"""Ground truth: what is in view (boxes, masks), who holds what, and which relations of the language hold.

Relations are computed from the 3-D state of the scene, with these readings (thresholds below):

* ``closeto(robot, l)``: the robot's centre is within ``CLOSE`` of l's footprint;
  ``closeto(robothand, hand)``: the hands are within ``HANDS_CLOSE``. ``closeto(robot, floor)``
  holds when an item lies on the floor within reach or the robot is close to no other landmark,
  so that picking up a dropped item needs no approach while "approach from the floor" still ends it.
* ``found(robot, x)``: x covers at least ``min_pixels`` of the current camera frame.
* ``infront(robot, l)``: l's centre is within ``FACING`` of the base's heading and within ``FACING_RANGE``.
* ``on(x, s)``: x rests (bottom within ``REST_GAP``) on one of s's surfaces, its centre over it, not held.
* ``inside(x, c)``: x's centre lies in c's inner box. ``clear(c)``: a lid or door is more than half open.
* ``left``, ``right``, ``behind`` from a point of view: by default the scene's fixed viewpoint
  (the doorway, looking in), so that they are the stable facts planning problems state;
  with ``viewpoint="camera"`` from the robot's head, as one image shows them (datasets).
  ``under`` from footprints (see :mod:`vexm_bt.robot.spatial`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from vexm_bt.atoms import Atom
from vexm_bt.planning.vocabulary import lab
from vexm_bt.robot.place import CLOSE, FACING, FACING_RANGE, FLOOR_REACH, HANDS_CLOSE  # the place checks' thresholds
from vexm_bt.robot.spatial import behind, left_of, under, view_of
from vexm_bt.sim import props
from vexm_bt.sim.geometry import wrap
from vexm_bt.sim.render import CameraModel, RenderResult, render
from vexm_bt.sim.robot import PAN_MOUNT

ITEM_CLOSE = 0.3  # m, between the centres of two items
REST_GAP = 0.03  # m, between an item's bottom and the surface it rests on

SURFACES = lab().surfaces
CONTAINERS = lab().containers
FIXTURES = lab().of_type("fixture")
AGENTS = ("robot", "person")
EFFECTORS = {"robot": "robothand", "person": "hand"}
OPENABLE = lab().openable
SENSED = ("closeto", "found", "free", "holding", "inside", "on", "infront", "left", "right", "under", "behind", "clear", "empty")


def min_pixels_for(camera: CameraModel) -> int:
    """Pixels an object must cover to count as seen: about 23 at 320x240, scaled with the image."""
    return max(20, round(0.0003 * camera.width * camera.height))


class Truth:
    """Ground truth of one scene, cached until something in it moves."""

    def __init__(self, scene, camera: CameraModel | None = None, min_pixels: int | None = None, viewpoint: str = "room"):
        if viewpoint not in ("room", "camera"):
            raise ValueError(f"viewpoint must be 'room' or 'camera', not {viewpoint!r}")
        self.scene = scene
        self.viewpoint = viewpoint
        self.camera = camera or CameraModel()
        self.min_pixels = min_pixels or min_pixels_for(self.camera)
        self._frame_version = -1
        self._frame: RenderResult | None = None
        self._labels: np.ndarray | None = None
        self._label_names: list[str] = []

    # -------------------------------------------------------------- the objects
    @property
    def items(self) -> list[str]:
        return [n for n, c in self.scene.classes.items() if c in props.ITEMS and n == c]

    @property
    def landmarks(self) -> list[str]:
        return [n for n in self.scene.layout.props if n != "person"]

    def objects(self) -> list[str]:
        """Every object of the language the scene has."""
        return [*self.items, *self.landmarks, *AGENTS, *EFFECTORS.values()]

    # -------------------------------------------------------------- the frame
    def frame(self) -> RenderResult:
        """The current camera view (re-rendered only after something moved)."""
        if self._frame is None or self._frame_version != self.scene.version:
            eye, fwd, up = self.scene.robot.camera_pose()
            self._frame = render(self.scene.pb, self.camera, eye, fwd, up, self.scene.layout.lighting)
            self._frame_version = self.scene.version
            self._labels = None
        return self._frame

    def labels(self) -> tuple[np.ndarray, list[str]]:
        """Per-pixel index into a list of names (-1: nothing the scene names)."""
        frame = self.frame()
        if self._labels is None:
            body, link = self.scene.decode(frame.seg)
            keys, inverse = np.unique((body + 1) * 4096 + (link + 2), return_inverse=True)
            names: list[str] = []
            table = np.full(len(keys), -1)
            for k, key in enumerate(keys):
                b, lk = int(key) // 4096 - 1, int(key) % 4096 - 2
                name = self.scene.name_at(b, lk) if b >= 0 else None
                if name is not None:
                    if name not in names:
                        names.append(name)
                    table[k] = names.index(name)
            self._labels = table[inverse.reshape(frame.seg.shape)]
            self._label_names = names
        return self._labels, self._label_names

    def pixel_counts(self) -> dict[str, int]:
        labels, names = self.labels()
        counts = np.bincount(labels[labels >= 0].ravel(), minlength=len(names))
        return {n: int(counts[i]) for i, n in enumerate(names)}

    def visible(self) -> set[str]:
        return {n for n, c in self.pixel_counts().items() if c >= self.min_pixels}

    def mask(self, name: str) -> np.ndarray:
        labels, names = self.labels()
        return labels == names.index(name) if name in names else np.zeros(labels.shape, bool)

    def boxes(self) -> dict[str, tuple[int, int, int, int]]:
        """Pixel boxes (x0, y0, x1, y1), inclusive, of everything visible."""
        out = {}
        for name in self.visible():
            ys, xs = np.nonzero(self.mask(name))
            out[name] = (int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max()))
        return out

    def hand_states(self) -> dict[str, str]:
        """'holding' or 'empty' for the robot's hand and the person's."""
        return {hand: ("holding" if self.scene.held_by(agent) else "empty") for agent, hand in EFFECTORS.items()}

    # -------------------------------------------------------------- relations
    def holds(self, atom: Atom) -> bool:
        """Whether a ground atom of the language is true now (unknown predicates are false)."""
        fn = getattr(self, "_" + atom.predicate.replace("-", "_"), None)
        try:
            return bool(fn(*atom.args)) if fn else False
        except (KeyError, TypeError, ValueError):
            return False  # an object the scene does not have, or the wrong arity

    def _closeto(self, a: str, b: str) -> bool:
        s = self.scene
        if {a, b} == {"robothand", "hand"}:
            return float(np.linalg.norm(s.robot.tcp() - s.person_hand())) <= HANDS_CLOSE
        if a in AGENTS:
            if b == "floor":
                return a == "robot" and self._robot_near_floor()
            x, y = (s.robot.x, s.robot.y) if a == "robot" else (s.person.x, s.person.y)
            if b in AGENTS and b != a:
                return s.footprint(b).distance(x, y) <= CLOSE
            if b in s.layout.props or b in s.items:
                return s.footprint(b).distance(x, y) <= CLOSE
            return False
        if a in s.items and b in s.items and a != b:
            return float(np.linalg.norm(s.centre(a) - s.centre(b))) <= ITEM_CLOSE
        return False

    def _robot_near_floor(self) -> bool:
        s = self.scene
        for item in self.items:
            if self._on(item, "floor") and s.footprint(item).distance(s.robot.x, s.robot.y) <= FLOOR_REACH:
                return True
        others = [n for n in (*self.landmarks, "person") if n != "floor"]
        return not any(self._closeto("robot", n) for n in others)

    def _found(self, r: str, x: str) -> bool:
        return r == "robot" and self.pixel_counts().get(x, 0) >= self.min_pixels

    def _free(self, agent: str, hand: str) -> bool:
        return EFFECTORS.get(agent) == hand and self.scene.held_by(agent) is None

    def _holding(self, agent: str, item: str) -> bool:
        return agent in AGENTS and self.scene.holder_of(item) == agent

    def _hashand(self, agent: str, hand: str) -> bool:
        return EFFECTORS.get(agent) == hand

    def _armstowed(self, r: str) -> bool:
        return r == "robot" and self.scene.robot.arm_stowed()

    def _inside(self, item: str, container: str) -> bool:
        s = self.scene
        prop = s.layout.props.get(container)
        if item not in s.items or prop is None or prop.inner() is None or s.holder_of(item):
            return False
        rect, z0, z1 = prop.inner()
        lo, hi = s.aabb(item)
        cx, cy, cz = (lo + hi) / 2
        # the middle of its box down in the inside, not its bottom: a hammer let fall into the toolbox came to rest
        # tilted against the front wall, its box reaching 1-2 cm below the inside's floor (and through the wall), and
        # the bottom's bound counted it out, plainly inside in the camera's view (put-away 9801, 9843 and 9849 in the
        # robot world, 2026-12-24)
        return rect.contains(cx, cy, 0.01) and z0 - REST_GAP <= cz <= z1 + 0.02

    def _on(self, item: str, surface: str) -> bool:
        s = self.scene
        prop = s.layout.props.get(surface)
        if item not in s.items or prop is None or s.holder_of(item):
            return False
        lo, hi = s.aabb(item)
        cx, cy = (lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2
        if surface == "floor":
            in_box = any(self._inside(item, c) for c in CONTAINERS if c in s.layout.props)
            return lo[2] <= REST_GAP and not in_box and prop.rect.contains(cx, cy)
        return any(sup.rect.contains(cx, cy, 0.02) and abs(lo[2] - sup.z) <= REST_GAP for sup in prop.supports())

    def _infront(self, r: str, target: str) -> bool:
        s = self.scene
        if r != "robot":
            return False
        if target == "floor":
            return self._robot_near_floor()
        centre = s.centre(target)
        if centre is None:
            return False
        bearing = wrap(math.atan2(centre[1] - s.robot.y, centre[0] - s.robot.x) - s.robot.yaw)
        return abs(bearing) <= FACING and s.footprint(target).distance(s.robot.x, s.robot.y) <= FACING_RANGE

    def _viewer(self) -> tuple[float, float, float]:
        if self.viewpoint == "room":
            return self.scene.layout.viewpoint
        rb = self.scene.robot
        pan, _ = rb.head()
        x, y, _ = rb.to_world((PAN_MOUNT[0], PAN_MOUNT[1], 0.0))
        return float(x), float(y), rb.yaw + pan

    def _views(self, a: str, b: str):
        if "floor" in (a, b) or a == b or not all(n in self.scene.layout.props or n in self.scene.items for n in (a, b)):
            return None, None
        vx, vy, heading = self._viewer()
        return view_of(self.scene.footprint(a), vx, vy, heading), view_of(self.scene.footprint(b), vx, vy, heading)

    def _left(self, a: str, b: str) -> bool:
        va, vb = self._views(a, b)
        return va is not None and vb is not None and left_of(va, vb)

    def _right(self, a: str, b: str) -> bool:
        return self._left(b, a)

    def _behind(self, a: str, b: str) -> bool:
        va, vb = self._views(a, b)
        return va is not None and vb is not None and behind(va, vb)

    def _under(self, a: str, b: str) -> bool:
        s = self.scene
        if "floor" in (a, b) or a == b:
            return False
        return under(s.footprint(a), self._mid_z(a), s.footprint(b), self._underside(b))

    def _mid_z(self, name: str) -> float:
        prop = self.scene.layout.props.get(name)
        if prop is not None and name != "person":
            return prop.spec.height / 2
        lo, hi = self.scene.aabb(name)
        return float(lo[2] + hi[2]) / 2

    def _underside(self, name: str) -> float:
        # what is under a table is below its top; what stands on a shelf's board is in it, not under it
        prop = self.scene.layout.props.get(name)
        if prop is not None and name != "person":
            return min((sup.z for sup in prop.supports()), default=prop.spec.height)
        return float(self.scene.aabb(name)[0][2])

    def _clear(self, thing: str) -> bool:
        return thing in OPENABLE and thing in self.scene.layout.props and self.scene.opening(thing) > 0.5

    def _empty(self, container: str) -> bool:
        prop = self.scene.layout.props.get(container)
        if prop is None or prop.inner() is None:
            return False
        return not any(self._inside(n, container) for n in self.scene.items)

    # -------------------------------------------------------------- all of it
    def candidates(self, about: Iterable[str] | None = None) -> list[Atom]:
        """Every type-correct sensed atom over the scene's objects (optionally mentioning ``about``)."""
        items, lms = self.items, self.landmarks
        physical = [*items, *[n for n in lms if n != "floor"], "person"]
        out: list[Atom] = []
        out += [Atom("closeto", ("robot", b)) for b in (*lms, "person", *items)]
        out += [Atom("closeto", ("robothand", "hand")), Atom("closeto", ("hand", "robothand"))]
        out += [Atom("found", ("robot", x)) for x in (*items, *[n for n in lms if n != "floor"], "person", "hand", "robothand")]
        out += [Atom("free", (a, h)) for a, h in EFFECTORS.items()]
        out += [Atom("holding", (a, x)) for a in AGENTS for x in items]
        out += [Atom("inside", (x, c)) for x in items for c in CONTAINERS if c in lms]
        out += [Atom("on", (x, s)) for x in items for s in SURFACES if s in lms]
        out += [Atom("infront", ("robot", b)) for b in (*lms, "person")]
        out += [Atom(p, (a, b)) for p in ("left", "right", "behind", "under") for a in physical for b in physical if a != b]
        out += [Atom("clear", (c,)) for c in OPENABLE if c in lms]
        out += [Atom("empty", (c,)) for c in CONTAINERS if c in lms]
        if about is not None:
            names = set(about)
            out = [a for a in out if names & set(a.args)]
        return out

    def atoms(self, about: Iterable[str] | None = None) -> set[Atom]:
        """The sensed atoms that hold now (optionally only those mentioning ``about``)."""
        return {a for a in self.candidates(about) if self.holds(a)}

    def state(self) -> set[Atom]:
        """Sensed atoms that hold plus the bookkeeping ones (hashand, armstowed)."""
        out = self.atoms()
        out |= {Atom("hashand", (a, h)) for a, h in EFFECTORS.items()}
        if self._armstowed("robot"):
            out.add(Atom("armstowed", ("robot",)))
        return out
