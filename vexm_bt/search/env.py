"""The visual-search environment (gymnasium): find the primal object with egocentric actions, seeing mental maps.

State: the robot's base pose (x, y, heading) and the head's pan and tilt in a seeded lab
layout, changed by a start kind (:mod:`vexm_bt.search.starts`). Observation: the mental
map of what the camera sees (ground-truth boxes with jitter, some detections dropped),
the previous action and the target class, both one-hot. Reward 1 when the target appears
in the mental map; the episode ends then, or is cut off after ``max_steps``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from vexm_bt.search.camera import BoxSet, CameraModel, Seen, look, sees
from vexm_bt.search.scene import ITEM_CLASSES, Scene, SceneCache, pose_free
from vexm_bt.search.starts import MAKERS, START_KINDS, Start, clamp_head
from vexm_bt.sim.geometry import wrap
from vexm_bt.vision.mental_map import CLASSES, Detection, Relation, class_index, render_mental_map

ACTIONS = ("look-left", "look-right", "look-up", "look-down", "move-forward", "move-backward", "turn-left", "turn-right")
HEAD_ACTIONS = tuple(k for k, name in enumerate(ACTIONS) if name.startswith("look"))  # a refocus chooses among these
MOVE_FRACTIONS = (1.0, 0.5, 0.25)  # a drive goes as far as the bumpers allow: the whole step, or half, or a quarter
START_TRIES = 200  # draws of a start state before giving up on a layout
LAYOUT_TRIES = 5  # layouts tried before giving up on a start kind


@dataclasses.dataclass(frozen=True)
class Motion:
    """The fixed quantity of each egocentric action."""

    pan: float = math.radians(30)
    tilt: float = math.radians(15)
    move: float = 0.4  # m
    turn: float = math.radians(45)


def apply_action(scene: Scene, pose: tuple[float, float, float], head: tuple[float, float], action: int,
                 motion: Motion) -> tuple[tuple[float, float, float], tuple[float, float], bool]:
    """The pose and head after one egocentric action, and whether anything moved (a limit or an obstacle stops it)."""
    name = ACTIONS[action]
    pan, tilt = head
    m = motion
    if name.startswith("look"):
        dp = {"look-left": m.pan, "look-right": -m.pan}.get(name, 0.0)
        dt = {"look-up": m.tilt, "look-down": -m.tilt}.get(name, 0.0)
        new = clamp_head(pan + dp, tilt + dt)
        return pose, new, abs(new[0] - pan) + abs(new[1] - tilt) > 1e-9
    x, y, yaw = pose
    if name.startswith("turn"):
        new_yaw = wrap(yaw + (m.turn if name == "turn-left" else -m.turn))
        if pose_free(scene, x, y, new_yaw):
            return (x, y, new_yaw), head, True
        return pose, head, False
    sign = 1.0 if name == "move-forward" else -1.0
    for frac in MOVE_FRACTIONS:
        d = sign * m.move * frac
        nx, ny = x + d * math.cos(yaw), y + d * math.sin(yaw)
        if pose_free(scene, nx, ny, yaw):
            return (nx, ny, yaw), head, True
    return pose, head, False


MOVABLE_CLASSES = (*ITEM_CLASSES, "person")  # what the lab's stream reads from pixels; the furniture is the robot's map


def recall_at(pixels: float, half: float, slope: float) -> float:
    """The visual stream's recall of a thing with ``pixels`` visible: 0.5 at ``half``, logistic in ln pixels."""
    return 1.0 / (1.0 + math.exp(-math.log(max(pixels, 1e-6) / half) / slope))


class SearchEnv(gym.Env):
    """Search the lab for one object; one step is one egocentric action."""

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(
        self,
        layout_seeds: Sequence[int] = range(0, 500),
        starts: Sequence[str] = START_KINDS,
        max_steps: int = 30,
        map_size: tuple[int, int] = (64, 48),
        drop_prob: float = 0.1,
        box_jitter: float = 0.05,
        min_pixels: float = 30.0,
        recall: tuple[float, float] | None = None,
        step_cost: float = 0.0,
        relations: bool = True,
        floor: bool = True,
        camera: CameraModel | None = None,
        motion: Motion | None = None,
        cache: SceneCache | None = None,
        render_mode: str | None = None,
    ):
        unknown = [s for s in starts if s not in MAKERS]
        if unknown:
            raise ValueError(f"unknown start kind {unknown[0]!r}; use one of {', '.join(START_KINDS)}")
        self.layout_seeds = list(layout_seeds)
        self.starts = tuple(starts)
        self.max_steps = max_steps
        self.map_size = map_size
        self.drop_prob = drop_prob
        self.box_jitter = box_jitter
        self.min_pixels = min_pixels
        self.recall = recall  # (pixels at recall 0.5, slope in ln pixels) of items and the person; None: drop_prob
        self._draws: dict[tuple, float] = {}  # (view, thing) -> its detection draw this episode: a view read twice reads alike
        self.step_cost = step_cost
        self.relations = relations
        self.floor = floor
        self.camera = camera or CameraModel()
        self.motion = motion or Motion()
        self.cache = cache or SceneCache()
        self.render_mode = render_mode
        w, h = map_size
        self.observation_space = spaces.Dict(
            {
                "map": spaces.Box(0, 255, (h, w, 3), np.uint8),
                "prev_action": spaces.Box(0.0, 1.0, (len(ACTIONS),), np.float32),
                "target": spaces.Box(0.0, 1.0, (len(CLASSES),), np.float32),
            }
        )
        self.action_space = spaces.Discrete(len(ACTIONS))
        self._start: Start | None = None
        self._map = np.zeros((h, w, 3), np.uint8)

    # ------------------------------------------------------------------ gym API

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Draw a layout and a start. ``options``: ``start`` (a start kind) and ``layout_seed``."""
        super().reset(seed=seed)
        options = options or {}
        kind = options.get("start") or self.starts[int(self.np_random.integers(len(self.starts)))]
        if kind not in MAKERS:
            raise ValueError(f"unknown start kind {kind!r}; use one of {', '.join(START_KINDS)}")
        asked = options.get("layout_seed")
        start = None
        for k in range(LAYOUT_TRIES):
            # a layout may lack what a start needs (every item on the floor): move on to another, reproducibly
            if asked is None:
                layout_seed = self.layout_seeds[int(self.np_random.integers(len(self.layout_seeds)))]
            else:
                layout_seed = int(asked) + k * 7_777_777
            self.layout_seed = int(layout_seed)
            start = self._draw_start(kind, self.cache.get(self.layout_seed))
            if start is not None:
                break
        if start is None:
            raise RuntimeError(f"no '{kind}' start with the target out of view in {LAYOUT_TRIES} layouts")
        self._start = start
        self._draws = {}
        self.scene = start.scene
        self.boxes = BoxSet.of(self.scene.things)
        self.target = start.target
        self.target_cls = self.scene.things[start.target].cls
        self.pose = start.pose
        self.head = start.head
        self.steps = 0
        self._looks: dict[tuple, list[Seen]] = {}  # the scene is still within an episode: a view seen again is not recomputed
        self.prev_action: int | None = None
        self.blocked = False
        found = self._observe()
        return self._obs(), self._info(found)

    def step(self, action: int):
        if self._start is None:
            raise RuntimeError("call reset() before step()")
        action = int(action)
        if not 0 <= action < len(ACTIONS):
            raise ValueError(f"action {action} outside 0..{len(ACTIONS) - 1}")
        self.blocked = not self._apply(action)
        self.prev_action = action
        self.steps += 1
        found = self._observe()
        reward = 1.0 if found else -self.step_cost
        truncated = not found and self.steps >= self.max_steps
        return self._obs(), reward, found, truncated, self._info(found)

    def render(self) -> np.ndarray:
        """The current mental map (rgb_array)."""
        return self._map.copy()

    # ------------------------------------------------------------------ internals

    def _draw_start(self, kind: str, scene: Scene) -> Start | None:
        for _ in range(START_TRIES):
            start = MAKERS[kind](scene.copy(), self.np_random)
            if start is None:
                continue
            boxes = BoxSet.of(start.scene.things)
            if not sees(boxes, self.camera, start.pose, start.head, start.target, self.min_pixels,
                        self._floor_extent(start.scene)):
                return start
        return None

    def _apply(self, action: int) -> bool:
        """Carry out one action; False when it could not move at all (a limit or an obstacle)."""
        self.pose, self.head, moved = apply_action(self.scene, self.pose, self.head, action, self.motion)
        return moved

    def _observe(self) -> bool:
        """Look, make the noisy detections and the map; whether the target is in it."""
        key = tuple(round(v, 6) for v in (*self.pose, *self.head))
        seen = self._looks.get(key)
        if seen is None:
            seen = [
                s
                for s in look(self.boxes, self.camera, *self.pose, *self.head, self._floor_extent(self.scene))
                if s.pixels >= self.min_pixels and self._cls(s.name) is not None
            ]
            self._looks[key] = seen
        rng = self.np_random
        dets: list[Detection] = []
        names: list[str] = []
        w, h = self.camera.width, self.camera.height
        for s in seen:
            if not self._detected(s, key, rng):
                continue
            x0, y0, x1, y1 = s.box
            bw, bh = x1 - x0, y1 - y0
            j = rng.normal(0.0, self.box_jitter, 4) * np.array([bw, bh, bw, bh])
            nx0, ny0 = np.clip(x0 + j[0], 0, w), np.clip(y0 + j[1], 0, h)
            nx1, ny1 = np.clip(x1 + j[2], 0, w), np.clip(y1 + j[3], 0, h)
            if nx1 <= nx0 or ny1 <= ny0:  # jitter collapsed the box: keep the true one
                nx0, ny0, nx1, ny1 = x0, y0, x1, y1
            depth = s.patch if s.patch is not None else s.depth
            dets.append(Detection(self._cls(s.name), (float(nx0), float(ny0), float(nx1), float(ny1)), 1.0, depth))
            names.append(s.name)
        rels = self._relations(names) if self.relations else []
        self.detections = dets
        self._map = render_mental_map(
            dets, rels, size=self.map_size, reference=(w, h), depth_range=(self.camera.min_depth, self.camera.max_depth)
        )
        return self.target in names

    def _detected(self, seen, view: tuple, rng) -> bool:
        """Whether the detector reports ``seen`` in this view: an item or the person with the stream's recall for its
        visible pixels (drawn once per view and episode), anything else but for ``drop_prob``."""
        if self.recall is None or self._cls(seen.name) not in MOVABLE_CLASSES:
            return rng.random() >= self.drop_prob
        draw = self._draws.setdefault((view, seen.name), float(rng.random()))
        return draw < recall_at(seen.pixels, *self.recall)

    def _floor_extent(self, scene: Scene) -> tuple[float, float] | None:
        return scene.floor_extent if self.floor else None

    def _cls(self, name: str) -> str | None:
        # the floor is no thing of the scene: it is seen by the floor rays of the camera
        return "floor" if name == "floor" else self.scene.things[name].cls

    def _relations(self, names: list[str]) -> list[Relation]:
        index = {n: k for k, n in enumerate(names)}
        out = []
        for n, k in index.items():
            if n == "floor":
                continue
            thing = self.scene.things[n]
            if thing.cls in ITEM_CLASSES and thing.where in index:
                out.append(Relation("inside" if thing.where == "toolbox" else "on", k, index[thing.where]))
        return out

    def _obs(self) -> dict[str, np.ndarray]:
        prev = np.zeros(len(ACTIONS), np.float32)
        if self.prev_action is not None:
            prev[self.prev_action] = 1.0
        target = np.zeros(len(CLASSES), np.float32)
        target[class_index(self.target_cls)] = 1.0
        return {"map": self._map.copy(), "prev_action": prev, "target": target}

    def _info(self, found: bool) -> dict:
        return {
            "start": self._start.kind,
            "target": self.target,
            "layout_seed": self.layout_seed,
            "found": found,
            "steps": self.steps,
            "pose": self.pose,
            "head": self.head,
            "blocked": self.blocked,
        }
