"""The visual stream and its channel C_t = (u, F, V) (paper Sec. IV).

A channel is opened for each execution state: ``u`` are the atoms expected to hold (the check's
H or K), ``F`` the buffer of the last L frames taken in that state, ``V`` what the models made
of them (the perceived objects and the probability of each atom in ``u``). ``VisualStream``
holds the models (both detectors on one backbone, the DPM segmenter, the relation model) and
runs a frame through them.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections import deque
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from vexm_bt.atoms import Atom
from vexm_bt.vision import grasp, model_files
from vexm_bt.vision.detect import Detectors, FrameDetections
from vexm_bt.vision.geometry import CameraPose
from vexm_bt.vision.perception import Perception, perceive
from vexm_bt.vision.relations import FILE as RELATIONS_FILE
from vexm_bt.vision.relations import RelationModel
from vexm_bt.vision.segment import FILE as DPM_FILE
from vexm_bt.vision.segment import Segmenter

DEFAULT_BUFFER = 3
DEFAULT_THREADS = 2


@dataclasses.dataclass
class Channel:
    """C_t = (u, F, V): expected atoms, the frame buffer (detections with their RGB and depth) and the results."""

    u: tuple[Atom, ...]
    F: list[tuple[FrameDetections, np.ndarray, np.ndarray]]
    V: dict[Atom, float]
    perception: Perception | None = None
    timings_ms: dict[str, float] = dataclasses.field(default_factory=dict)


class VisualStream:
    """The models of the visual stream, loaded from ``models_dir``; ``buffer`` is L, the frames per channel."""

    def __init__(self, models_dir: Path | None = None, buffer: int = DEFAULT_BUFFER, threads: int | None = None,
                 with_relations: bool = True):
        if buffer < 1:
            raise ValueError("the frame buffer needs at least one frame")
        folder = Path(models_dir or model_files.MODELS_DIR)
        self.detectors = Detectors(folder, threads=threads or free_cores())
        self.segmenter = Segmenter.load(folder / DPM_FILE)
        self.grasp = grasp.load(folder)  # None: the hands model's holding share says whether the hand holds
        # the relation model is trained on this stream's perceptions, so training builds the stream without it
        self.relations = RelationModel.load(folder / RELATIONS_FILE) if with_relations else None
        self.buffer = buffer
        self.frames: deque = deque(maxlen=buffer)
        self.pose: CameraPose | None = None
        self._last: tuple[np.ndarray, FrameDetections] | None = None  # the last frame's colour and its detections
        # where the arm's forward kinematics puts the robot's grasp point now (base frame), or None: set by a world
        # whose robot reads its arm (perception.perceive says what it is for)
        self.own_hand: Callable[[], np.ndarray | None] | None = None
        # whether the arm says its hand holds nothing now (fingers open, or closed all the way), or None: set by a
        # world whose robot reads its fingers
        self.own_hand_empty: Callable[[], bool] | None = None
        # whether the arm says its fingers stopped on something now, or None: set likewise
        self.own_hand_holds: Callable[[], bool] | None = None
        # what a world with a map of the lab takes out of a perception (what is seen where the map says it cannot be),
        # or None: set by such a world
        self.vet: Callable[[Perception], Perception] | None = None

    def reset(self) -> None:
        """A new execution state: the old frames no longer show the world."""
        self.frames.clear()

    def push(self, rgb: np.ndarray, depth: np.ndarray, pose: CameraPose) -> FrameDetections:
        """Run a frame through the detectors and keep it in the buffer (the oldest drops out). The detectors are
        deterministic, so a colour image identical to the last one (a still scene rendered again: only the depth
        noise differs) reuses its detections."""
        if self._last is not None and self._last[0].shape == rgb.shape and np.array_equal(self._last[0], rgb):
            det = self._last[1]
        else:
            det = self.detectors.detect(rgb)
            self._last = (np.array(rgb, copy=True), det)
        if self.pose is not None and not same_pose(self.pose, pose):
            self.frames.clear()  # the camera moved: frames from the other view do not stack
        self.pose = pose
        self.frames.append((det, rgb, np.nan_to_num(np.asarray(depth, dtype=np.float64), nan=0.0, posinf=0.0)))
        return det

    def perceive(self) -> Perception:
        if not self.frames:
            raise RuntimeError("the stream has no frame: push one first")
        dets, rgbs, depths = zip(*self.frames)
        hand = self.own_hand() if self.own_hand is not None else None
        hand_empty = self.own_hand_empty() if self.own_hand_empty is not None else False
        hand_holds = self.own_hand_holds() if self.own_hand_holds is not None else False
        perception = perceive(dets, rgbs, depths, self.pose, self.segmenter, self.grasp, hand, hand_empty, hand_holds)
        return self.vet(perception) if self.vet is not None else perception

    def open_channel(self, u: Iterable[Atom]) -> Channel:
        """V for the atoms ``u`` from the frames in the buffer."""
        t0 = time.perf_counter()
        perception = self.perceive()
        t1 = time.perf_counter()
        u = tuple(u)
        values = self.relations.probabilities(u, perception)
        t2 = time.perf_counter()
        return Channel(u, list(self.frames), values, perception,
                       {"segment_ms": (t1 - t0) * 1000, "relations_ms": (t2 - t1) * 1000})


def free_cores() -> int:
    """The cores the models may use: OMP_NUM_THREADS where it is set (a run beside a training job gets 1), else 2."""
    value = os.environ.get("OMP_NUM_THREADS", "")
    return int(value) if value.isdigit() and int(value) > 0 else DEFAULT_THREADS


def same_pose(a: CameraPose, b: CameraPose, tol: float = 1e-3) -> bool:
    """Whether two camera poses are one view (frames taken from them stack in a buffer)."""
    return bool(np.allclose(a.eye, b.eye, atol=tol) and np.allclose(a.forward, b.forward, atol=tol))
