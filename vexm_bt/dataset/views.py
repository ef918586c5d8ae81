"""Labelled RGB-D images of random lab scenes: PNGs, a COCO-style JSON and per-image relations (see FORMAT.md)."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from vexm_bt.atoms import Atom
from vexm_bt.planning.vocabulary import lab
from vexm_bt.sim import robot as rb
from vexm_bt.sim.drivers import SimArm
from vexm_bt.sim.geometry import wrap
from vexm_bt.sim.render import CameraModel, sensor_depth
from vexm_bt.sim.scene import Scene, build_scene
from vexm_bt.sim.truth import Truth
from vexm_bt.vision.rle import encode_rle

VIEWS_PER_SCENE = 4  # images taken in one scene before a new one is built
# share of viewpoints that face a free item from where a task would stand (0.6-1.4 m): the items are
# what the checks ask about, and a view of the whole room shows them at a few pixels
ITEM_VIEW_SHARE = 0.4
ITEM_CLASSES = lab().items
LANDMARK_CLASSES = lab().landmarks
CATEGORIES: list[dict] = (
    [{"id": i + 1, "name": n, "supercategory": "item"} for i, n in enumerate(ITEM_CLASSES)]
    + [{"id": len(ITEM_CLASSES) + i + 1, "name": n, "supercategory": "landmark"} for i, n in enumerate(LANDMARK_CLASSES)]
)
for _name, _super in (("person", "agent"), ("robothand_empty", "hand"), ("robothand_holding", "hand"),
                      ("hand_empty", "hand"), ("hand_holding", "hand"), ("distractor", "other")):
    CATEGORIES.append({"id": len(CATEGORIES) + 1, "name": _name, "supercategory": _super})
CATEGORY_ID = {c["name"]: c["id"] for c in CATEGORIES}


def category_of(scene: Scene, truth: Truth, name: str) -> tuple[str, str | None] | None:
    """(category, hand state) of a named thing, or None for what is not annotated (walls, the robot's body)."""
    states = truth.hand_states()
    if name == "robothand":
        return f"robothand_{states['robothand']}", states["robothand"]
    if name == "hand":
        return f"hand_{states['hand']}", states["hand"]
    if name == "lefthand":
        return "hand_empty", "empty"
    if name in scene.items:
        return (name if name in ITEM_CLASSES else "distractor"), None
    if name in LANDMARK_CLASSES or name == "person":
        return name, None
    return None


# ------------------------------------------------------------------ random states and viewpoints


def _shuffle_state(scene: Scene, rng: np.random.Generator) -> None:
    """Vary what a scene shows: things in hands, on the floor, lids and the door open."""
    items = [n for n in scene.items if n in ITEM_CLASSES]
    rng.shuffle(items)
    if rng.random() < 0.35 and items:
        scene.put_in_hand(items.pop(), "robot")  # the viewpoint raises the arm into view
    if rng.random() < 0.35 and items:
        scene.put_in_hand(items.pop(), "person")
    box = scene.layout.props.get("toolbox")
    if box is not None and box.inner() is not None and rng.random() < 0.35 and items:
        # an item inside the toolbox (the relation data needs positive Inside and non-Empty samples)
        rect, z0, _ = box.inner()
        x, y = rect.to_world(rng.uniform(-0.4, 0.4) * rect.hx, rng.uniform(-0.3, 0.3) * rect.hy)
        scene.put(items.pop(), x, y, z0, yaw=rect.yaw + rng.uniform(-0.2, 0.2))
        scene.settle(240)
    if rng.random() < 0.3 and items:
        body = scene.robot
        a = rng.uniform(-math.pi, math.pi)
        x, y = body.x + 1.2 * math.cos(a), body.y + 1.2 * math.sin(a)
        if scene.layout.room_rect.grown(-0.3).contains(x, y) and not any(
                p.rect.contains(x, y, 0.1) for n, p in scene.layout.props.items() if n != "floor"):
            scene.drop(items.pop(), x, y, rng=rng)
            scene.settle(480)
    scene.set_opening("toolbox", float(rng.random() < 0.5))
    scene.set_opening("door", float(rng.random() < 0.3))


def _viewpoint(scene: Scene, arm: SimArm, rng: np.random.Generator) -> None:
    """Stand somewhere a robot would (by a landmark, or at random) and look at something."""
    props_ = [n for n in scene.layout.props if n != "floor"]
    target = props_[int(rng.integers(len(props_)))]
    prop = scene.layout.props[target]
    x, y, yaw = prop.approach_pose()
    free_items = [n for n in scene.items if n in ITEM_CLASSES and not scene.holder_of(n)]
    item_view = bool(free_items) and rng.random() < ITEM_VIEW_SHARE
    if rng.random() < (0.25 if item_view else 0.5):  # back off: more of the room in view
        back = rng.uniform(0.2, 1.5)
        x, y = x - back * math.cos(yaw), y - back * math.sin(yaw)
    x, y = x + rng.uniform(-0.2, 0.2), y + rng.uniform(-0.2, 0.2)
    room = scene.layout.room_rect.grown(-0.3)
    x, y = float(np.clip(x, -room.hx, room.hx)), float(np.clip(y, -room.hy, room.hy))
    look = prop.look_point() + rng.uniform(-0.25, 0.25, 3)
    if item_view:
        item = free_items[int(rng.integers(len(free_items)))]
        centre = scene.centre(item)
        for _ in range(8 if centre is not None else 0):
            # face the item from about where a task stands to pick it up (0.6-1.4 m away), off the furniture
            a = math.atan2(y - centre[1], x - centre[0]) + rng.uniform(-0.8, 0.8)
            r = rng.uniform(0.6, 1.4)
            sx, sy = float(centre[0] + r * math.cos(a)), float(centre[1] + r * math.sin(a))
            if room.contains(sx, sy) and not any(p.rect.contains(sx, sy, 0.25) for n, p in scene.layout.props.items() if n != "floor"):
                x, y, yaw = sx, sy, math.atan2(centre[1] - sy, centre[0] - sx)
                look = np.asarray(centre) + rng.uniform(-0.08, 0.08, 3)
                break
    body = scene.robot
    body.set_pose(x, y, wrap(yaw + rng.uniform(-0.4, 0.4)))
    pan, tilt = body.head_angles_to(look)
    body.set_head(float(np.clip(pan, -2.7, 2.7)), float(np.clip(tilt, -0.8, 0.5)))
    if scene.held_by("robot") or rng.random() < 0.3:  # the hand in view, now and then
        ahead = body.to_world((0.55, rng.uniform(-0.15, 0.15), rng.uniform(0.7, 1.0)))
        joints, _ = arm.solve(body.to_base(ahead), (math.pi / 2, 2 * math.pi / 3, math.pi))
        if joints is not None:
            body.set_arm(joints)
    elif not body.arm_stowed():
        body.set_arm(rb.STOW)
    scene.sync()


# ------------------------------------------------------------------ writing


def _atoms_json(truth: Truth, visible: set[str]) -> list[dict]:
    out = []
    for atom in sorted(truth.atoms(), key=str):
        args = [a for a in atom.args if a != "robot"]
        out.append({"atom": str(atom), "predicate": atom.predicate, "args": list(atom.args),
                    "visible": all(a in visible for a in args)})
    return out


@dataclasses.dataclass
class SceneView:
    """One rendered view of a random scene: the image, the sensor's depth, the camera and the truth."""

    scene: Scene
    truth: Truth
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) metres, 0 = no reading
    camera: CameraModel

    @property
    def scene_seed(self) -> int:
        return int(self.scene.layout.seed)

    def camera_in_base(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Eye, forward and up of the camera in the robot's base frame (what the PTU's angles give a real robot)."""
        return self.scene.robot.camera_in_base()

    def camera_in_world(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.scene.robot.camera_pose()

    @property
    def layout(self):
        """The scene's layout: the robot's map of the lab, exactly."""
        return self.scene.layout

    @property
    def robot_pose(self) -> tuple[float, float, float]:
        """The base's pose in the world (x, y, yaw): its odometry, in the simulator."""
        body = self.scene.robot
        return float(body.x), float(body.y), float(body.yaw)

    def annotated(self) -> list[tuple[str, str, str | None, np.ndarray, tuple[int, int, int, int]]]:
        """(name, category, hand state, mask, box x0 y0 x1 y1 with exclusive ends) of each annotated thing in view."""
        out = []
        for obj in sorted(self.truth.visible()):
            cat = category_of(self.scene, self.truth, obj)
            if cat is None:
                continue
            mask = self.truth.mask(obj)
            ys, xs = np.nonzero(mask)
            out.append((obj, cat[0], cat[1], mask, (int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1)))
        return out

    def atoms_json(self) -> list[dict]:
        return _atoms_json(self.truth, self.truth.visible())

    def labelled_atoms(self) -> list[tuple[Atom, bool]]:
        """The atoms one can hope to read off this view (found, or all objects in view), with their truth."""
        visible = self.truth.visible()
        return [(atom, self.truth.holds(atom)) for atom in self.truth.candidates()
                if atom.predicate == "found" or all(a in visible for a in atom.args if a != "robot")]

    def freeze(self) -> FrozenView:
        """Everything this view shows, computed now: the scene moves on, the record stays."""
        return FrozenView(self.rgb.copy(), self.depth.copy(), self.camera, self.scene_seed, self.camera_in_base(),
                          self.camera_in_world(), self.annotated(), self.atoms_json(), self.labelled_atoms(),
                          self.layout, self.robot_pose)


@dataclasses.dataclass
class FrozenView:
    """A :class:`SceneView` taken out of its scene (what a task run records at its checks): the same readings."""

    rgb: np.ndarray
    depth: np.ndarray
    camera: CameraModel
    scene_seed: int
    base_pose: tuple[np.ndarray, np.ndarray, np.ndarray]
    world_pose: tuple[np.ndarray, np.ndarray, np.ndarray]
    _annotated: list
    _atoms_json: list[dict]
    _labelled: list[tuple[Atom, bool]]
    layout: object = None  # the scene's layout (its map), which does not move
    robot_pose: tuple[float, float, float] | None = None

    def camera_in_base(self):
        return self.base_pose

    def camera_in_world(self):
        return self.world_pose

    def annotated(self):
        return self._annotated

    def atoms_json(self):
        return self._atoms_json

    def labelled_atoms(self):
        return self._labelled


def sample_views(scene_seeds: Iterable[int], rng: np.random.Generator, camera: CameraModel,
                 views_per_scene: int = VIEWS_PER_SCENE) -> Iterator[SceneView]:
    """Views of random scenes, ``views_per_scene`` of each scene in ``scene_seeds``: random hand contents,
    lid and door states and dropped items (from ``rng``), then random robot viewpoints. The scene is
    closed when the next one is built or the generator is closed."""
    scene: Scene | None = None
    try:
        for scene_seed in scene_seeds:
            if scene is not None:
                scene.close()
            scene = build_scene(int(scene_seed))
            truth = Truth(scene, camera, viewpoint="camera")
            arm = SimArm(scene)
            _shuffle_state(scene, rng)
            for _ in range(views_per_scene):
                _viewpoint(scene, arm, rng)
                frame = truth.frame()
                yield SceneView(scene, truth, frame.rgb, sensor_depth(frame.depth, camera, rng), camera)
    finally:
        if scene is not None:
            scene.close()


def scene_views(scene_seeds: Iterable[int]) -> Iterator[SceneView]:
    """``VIEWS_PER_SCENE`` views of each scene seed, the draws seeded by the first seed (as training and the
    evaluations take them)."""
    seeds = list(scene_seeds)
    return sample_views(seeds, np.random.default_rng(seeds[0] if seeds else 0), CameraModel())


class DatasetWriter:
    """Writes views as ``rgb/NNNNNN.png``, ``depth/NNNNNN.png`` (uint16 millimetres, 0 = no reading) and, on
    :meth:`close` and every ``FLUSH_EVERY`` images, ``annotations.json`` (COCO: images, annotations with box, RLE mask and category, the
    categories; plus per-image relations). ``vexm_bt/dataset/FORMAT.md`` documents it all."""

    FLUSH_EVERY = 50  # images: a run stopped part-way leaves a readable dataset of what it wrote

    def __init__(self, out: Path, seed: int, source: str = "random viewpoints"):
        self.out = Path(out)
        (self.out / "rgb").mkdir(parents=True, exist_ok=True)
        (self.out / "depth").mkdir(parents=True, exist_ok=True)
        self.seed, self.source = seed, source
        self.images: list[dict] = []
        self.annotations: list[dict] = []
        self.relations: list[dict] = []

    def add(self, view: SceneView | FrozenView) -> None:
        import cv2

        i = len(self.images)
        name = f"{i:06d}.png"
        height, width = view.rgb.shape[:2]
        cv2.imwrite(str(self.out / "rgb" / name), view.rgb[:, :, ::-1])
        cv2.imwrite(str(self.out / "depth" / name), np.round(np.nan_to_num(view.depth, nan=0.0, posinf=0.0) * 1000.0).astype(np.uint16))
        k = view.camera.intrinsics
        eye, fwd, up = view.camera_in_world()
        self.images.append({"id": i, "file_name": f"rgb/{name}", "depth_file": f"depth/{name}", "width": width, "height": height,
                            "scene_seed": view.scene_seed, "intrinsics": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy},
                            "camera": {"eye": eye.tolist(), "forward": fwd.tolist(), "up": up.tolist()}, "depth_scale": 0.001})
        for obj, cat, state, mask, (x0, y0, x1, y1) in view.annotated():
            self.annotations.append({"id": len(self.annotations) + 1, "image_id": i, "category_id": CATEGORY_ID[cat], "name": obj,
                                     "bbox": [x0, y0, x1 - x0, y1 - y0], "area": int(mask.sum()), "iscrowd": 0,
                                     "segmentation": encode_rle(mask), **({"hand_state": state} if state else {})})
        self.relations.append({"image_id": i, "atoms": view.atoms_json()})
        if len(self.images) % self.FLUSH_EVERY == 0:
            self.close()

    def close(self) -> Path:
        doc = {"info": {"description": "vexm_bt simulated lab", "seed": self.seed, "images": len(self.images),
                        "source": self.source, "format": "vexm_bt/dataset/FORMAT.md"},
               "images": self.images, "annotations": self.annotations, "categories": CATEGORIES, "relations": self.relations}
        path = self.out / "annotations.json"
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(doc), encoding="utf-8")
        tmp.replace(path)  # a reader never sees half a file
        return path


def write_dataset(n: int, seed: int, out: Path, width: int = 320, height: int = 240, progress: bool = True,
                  views: str = "random") -> Path:
    """Write ``n`` labelled images under ``out`` (see :class:`DatasetWriter`): of random scenes from random
    viewpoints, or (``views="tasks"``) the views lab task runs take at their checks
    (:mod:`vexm_bt.dataset.task_views`). Returns the annotation file's path."""
    from rich.progress import track

    rng = np.random.default_rng(seed)
    if views == "tasks":
        from vexm_bt.dataset.task_views import task_views

        writer = DatasetWriter(out, seed, source="task checks")
        source = task_views(seed)
    else:
        camera = CameraModel(width=width, height=height)
        writer = DatasetWriter(out, seed)
        scene_seeds = (int(rng.integers(2**31)) for _ in itertools.count())  # drawn as each scene is built
        source = sample_views(scene_seeds, rng, camera)
    for view in track(itertools.islice(source, n), total=n, description="rendering lab images", disable=not progress):
        writer.add(view)
    source.close()
    return writer.close()
