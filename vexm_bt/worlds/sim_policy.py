"""The learned visual search (A3C-LSTM) inside the simulated lab: one policy step per poll on the sim drivers.

Each poll builds the observation the policy was trained on (:class:`vexm_bt.search.env.SearchEnv`):
the mental map of what the camera sees now, drawn by :mod:`vexm_bt.vision.mental_map` at the
config's size, plus the previous action and the target class as one-hots. The detections are
the simulator's ground truth for the current frame (segmentation and true depth), read with
the environment's rules: a thing counts where its pixels lie in the sensor's depth range, at
least ``min_pixels`` of them (of a 320x240 image), drawn with its mean depth; the floor, when
the config shows it, on the environment's coarse grid; ``on``/``inside`` lines from an item to
its visible support. The action then runs on the PTU or the base with the environment's fixed
quantities, and the ground truth says whether the target is in view.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from vexm_bt.atoms import Atom
from vexm_bt.drivers.goals import GoalHandle, GoalStatus
from vexm_bt.search.agent import SearchAgent
from vexm_bt.search.camera import FLOOR_GRID
from vexm_bt.search.env import ACTIONS, HEAD_ACTIONS, MOVE_FRACTIONS, Motion
from vexm_bt.sim.geometry import wrap
from vexm_bt.vision.mental_map import CLASSES, Detection, Relation, class_index, render_mental_map
from vexm_bt.worlds.sim_scan import SimSearch

POLICY_NAME = "a3c-lstm"
REFERENCE_PIXELS = 320 * 240  # the image the config's min_pixels is counted in
MAX_SLICES = 8  # driver polls one action may take within a poll: a 45-degree turn takes 2, a 0.4 m move 2
PERSON_PARTS = ("person", "hand", "lefthand")  # one thing in the environment's scene: the person's boxes include the hands

def detectable_class(scene, name: str) -> str | None:
    """The class a thing has in the policy's world, or None for what its detector never saw (robot, walls, distractors)."""
    if name in PERSON_PARTS:
        return "person"
    if name in scene.layout.items:
        # held things are part of their holder there (searches start with none held)
        return None if scene.holder_of(name) else scene.layout.items[name].cls
    if name in scene.layout.props and name != "floor":
        return name if name in CLASSES else None
    return None


def ground_truth_detections(lab, min_pixels: float, floor: bool) -> tuple[list[Detection], list[str]]:
    """What the camera sees now, as SearchEnv's detections: ground-truth boxes, nearest first, and their names."""
    truth, scene = lab.truth, lab.scene
    frame = truth.frame()
    labels, names = truth.labels()
    cam = truth.camera
    h, w = labels.shape
    depth = frame.depth
    in_range = (depth >= cam.min_depth) & (depth <= cam.max_depth)
    threshold = min_pixels * (w * h) / REFERENCE_PIXELS
    groups: dict[str, list[int]] = {}
    for k, name in enumerate(names):
        cls = detectable_class(scene, name)
        if cls is not None:
            groups.setdefault("person" if cls == "person" and name in PERSON_PARTS else name, []).append(k)
    found: list[tuple[float, str, Detection]] = []
    for name, ks in groups.items():
        mask = np.isin(labels, ks) & in_range
        count = int(mask.sum())
        if count < threshold:
            continue
        ys, xs = np.nonzero(mask)
        box = (float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1))
        d = float(depth[mask].mean())
        found.append((d, name, Detection(detectable_class(scene, name), box, 1.0, d)))
    if floor and "floor" in names:
        seen = _floor_detection(labels == names.index("floor"), depth, in_range)
        if seen is not None:
            found.append((seen.median_depth() or 0.0, "floor", seen))
    found.sort(key=lambda f: f[0])
    return [f[2] for f in found], [f[1] for f in found]


def _floor_detection(mask: np.ndarray, depth: np.ndarray, in_range: np.ndarray) -> Detection | None:
    # SearchEnv sees the floor through a coarse grid of rays: sample the frame at the same cell centres
    gx, gy = FLOOR_GRID
    h, w = mask.shape
    us = ((np.arange(gx) + 0.5) / gx * w).astype(int)
    vs = ((np.arange(gy) + 0.5) / gy * h).astype(int)
    ok = (mask & in_range)[np.ix_(vs, us)]
    if not ok.any():
        return None
    grid = np.where(ok, depth[np.ix_(vs, us)], 0.0)
    rows, cols = np.flatnonzero(ok.any(axis=1)), np.flatnonzero(ok.any(axis=0))
    cw, ch = w / gx, h / gy
    box = (float(cols[0] * cw), float(rows[0] * ch), float((cols[-1] + 1) * cw), float((rows[-1] + 1) * ch))
    return Detection("floor", box, 1.0, grid[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1])


def support_relations(truth, names: list[str]) -> list[Relation]:
    """An ``on`` or ``inside`` line from each visible item to the visible thing it rests on or in (as SearchEnv draws)."""
    index = {n: k for k, n in enumerate(names)}
    out = []
    for item, k in index.items():
        if item not in truth.scene.layout.items:
            continue
        for support, j in index.items():
            if support == item or support in truth.scene.layout.items:
                continue
            if truth.holds(Atom("inside", (item, support))):
                out.append(Relation("inside", k, j))
                break
            if truth.holds(Atom("on", (item, support))):
                out.append(Relation("on", k, j))
                break
    return out


def observation(lab, config, target_cls: str, prev_action: int | None,
                map_source: Callable[[tuple[int, int]], np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """The policy's input now: mental map, previous action and target one-hots, as SearchEnv._obs makes them.

    ``map_source(size)`` gives the mental map of the visual stream (vision checks); without it the map
    is drawn from the simulator's ground-truth boxes."""
    if map_source is not None:
        m = map_source((config.map_width, config.map_height))
    else:
        dets, names = ground_truth_detections(lab, config.min_pixels, config.show_floor)
        cam = lab.truth.camera
        # no detection noise: these are the oracle's boxes; SearchEnv's jitter and drops stand in for a detector's errors
        m = render_mental_map(dets, support_relations(lab.truth, names), size=(config.map_width, config.map_height),
                              reference=(cam.width, cam.height), depth_range=(cam.min_depth, cam.max_depth))
    prev = np.zeros(len(ACTIONS), np.float32)
    if prev_action is not None:
        prev[prev_action] = 1.0
    target = np.zeros(len(CLASSES), np.float32)
    target[class_index(target_cls)] = 1.0
    return {"map": m, "prev_action": prev, "target": target}


def target_class(scene, target: str) -> str:
    """The class one-hot the policy is asked to find (items by their class, landmarks and the person by name)."""
    if target in scene.layout.items:
        return scene.layout.items[target].cls
    return scene.classes.get(target, target)


# ------------------------------------------------------------------ the search


class PolicySearch(SimSearch):
    """Look for ``target`` with the learned policy; succeeds with what the robot then sees about it."""

    policy = POLICY_NAME

    def __init__(self, lab, target: str, budget: int, perceive: Callable[[list[str]], dict[Atom, float]], agent: SearchAgent,
                 seen: Callable[[str], float] | None = None, motion: Motion | None = None,
                 map_source: Callable[[tuple[int, int]], np.ndarray] | None = None, head_first: int = 0):
        super().__init__(lab, target, budget, perceive, seen)
        self.agent = agent
        self.head_first = head_first  # steps in which the policy chooses among the head's actions alone (a refocus)
        self.map_source = map_source
        self.motion = motion or Motion()
        self.state = agent.initial_state()
        self.prev_action: int | None = None
        self.target_cls = target_class(lab.scene, target)
        self.blocked = 0  # actions a limit or an obstacle stopped (for diagnosis)
        self._goal: GoalHandle | None = None

    def _step(self) -> str:
        action = self._choose()
        self._execute(ACTIONS[action])
        self.prev_action = action
        return ACTIONS[action]

    def _choose(self) -> int:
        obs = observation(self.lab, self.agent.config, self.target_cls, self.prev_action, self.map_source)
        allowed = HEAD_ACTIONS if self.steps < self.head_first else None
        action, self.state = self.agent.act(obs, self.state, allowed=allowed)
        return action

    def _execute(self, name: str) -> None:
        """Carry out one egocentric action on the drivers, to its end (a few driver slices at most)."""
        goal = self._start(name)
        if goal is None:
            self.blocked += 1
            self.lab.scene.advance(self.lab.rig.base.poll_dt)  # trying takes a moment too
            return
        self._goal = goal
        for _ in range(MAX_SLICES):
            if goal.poll() is not GoalStatus.RUNNING:
                break
        else:
            goal.cancel()  # cannot happen with the env's quantities and the rig's speeds; never hold a tick
        self._goal = None

    def _start(self, name: str) -> GoalHandle | None:
        """The driver goal of an action, or None when a limit or an obstacle stops it before it moves."""
        rig, body, m = self.lab.rig, self.lab.scene.robot, self.motion
        if name.startswith("look"):
            pan, tilt = body.head()
            lim = rig.head.limits
            dp = {"look-left": m.pan, "look-right": -m.pan}.get(name, 0.0)
            dt = {"look-up": m.tilt, "look-down": -m.tilt}.get(name, 0.0)
            new_pan = float(np.clip(pan + dp, lim.pan_min, lim.pan_max))
            new_tilt = float(np.clip(tilt + dt, lim.tilt_min, lim.tilt_max))
            if abs(new_pan - pan) + abs(new_tilt - tilt) < lim.resolution:
                return None
            return rig.head.move_to(new_pan, new_tilt)
        if name.startswith("turn"):
            turn = m.turn if name == "turn-left" else -m.turn
            if not self._free(body.x, body.y, wrap(body.yaw + turn)):
                return None
            return rig.base.move_relative(0.0, turn)
        sign = 1.0 if name == "move-forward" else -1.0
        for frac in MOVE_FRACTIONS:
            d = sign * m.move * frac
            if self._free(body.x + d * math.cos(body.yaw), body.y + d * math.sin(body.yaw), body.yaw):
                return rig.base.move_relative(d, 0.0)
        return None

    def _free(self, x: float, y: float, yaw: float) -> bool:
        return self.lab.free_pose(x, y, yaw)

    def _cancel(self) -> None:
        if self._goal is not None:
            self._goal.cancel()


class RandomSearch(PolicySearch):
    """Uniformly random egocentric actions on the same drivers (the baseline of ``vexm eval search --world sim``)."""

    policy = "random"

    def __init__(self, lab, target: str, budget: int, perceive: Callable[[list[str]], dict[Atom, float]], seed: int,
                 seen: Callable[[str], float] | None = None, motion: Motion | None = None):
        super().__init__(lab, target, budget, perceive, _NoAgent(), seen, motion)
        self.rng = np.random.default_rng(seed)

    def _choose(self) -> int:
        return int(self.rng.integers(len(ACTIONS)))


class ReplaySearch(PolicySearch):
    """A given list of actions, then nothing more (replays a path planned elsewhere, e.g. the box model's shortest)."""

    policy = "replay"

    def __init__(self, lab, target: str, actions: list[int], perceive: Callable[[list[str]], dict[Atom, float]],
                 seen: Callable[[str], float] | None = None, motion: Motion | None = None):
        super().__init__(lab, target, len(actions), perceive, _NoAgent(), seen, motion)
        self.actions = list(actions)

    def _choose(self) -> int:
        return self.actions[self.steps]


class _NoAgent:
    """The agent slot of a search that chooses its own actions."""

    def initial_state(self) -> None:
        return None
