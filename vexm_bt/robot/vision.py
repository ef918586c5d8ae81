"""Checks answered by the visual stream on the robot's camera frames (``--checks vision``), and poses from its boxes.

A check first fills the stream's buffer with L new frames from the ``Camera`` driver (a goal:
RUNNING while frames arrive), each with the camera's pose in the base frame from the PTU's
angles (:func:`vexm_bt.robot.head.camera_pose`); the stream then gives each atom its probability.
Every frame's detections move the items and the person to where their boxes show them, back
-projected on depth (:class:`StreamPoses`), so the skills have poses without a truth topic.
The head is where the last action pointed it (actions look at what they act on).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from vexm_bt.atoms import Atom
from vexm_bt.drivers.base import Camera, PanTilt
from vexm_bt.drivers.goals import GoalHandle
from vexm_bt.robot.head import box_point, camera_pose
from vexm_bt.robot.poses import Perception

MIN_SCORE = 0.5  # a detection this sure moves its thing
FRAME_TIMEOUT = 3.0  # s for the camera to give the frames of one look


class StreamPoses(Perception):
    """Where the stream last saw each thing (world frame); no atoms (those are the checks' business)."""

    def __init__(self):
        self.poses: dict[str, np.ndarray] = {}
        self._stamp: float | None = None

    def pose(self, name: str) -> np.ndarray | None:
        return self.poses.get("person" if name == "hand" and "hand" not in self.poses else name)

    def stamp(self) -> float | None:
        return self._stamp


class VisionChecks:
    """The stream over the robot's camera: ``look`` fills the buffer, ``sense`` reads the channel."""

    def __init__(self, stream, camera: Camera, head: PanTilt, where, poses: StreamPoses | None = None):
        self.stream, self.camera, self.head, self.where = stream, camera, head, where
        self.poses = poses or StreamPoses()
        self.last_stamp: float | None = None
        self.last: dict[Atom, float] = {}

    def new_state(self) -> None:
        """An action or a search step changed what the frames show."""
        self.stream.reset()
        self.last = {}

    def push_frame(self) -> bool:
        """Read the newest frame; push it if it is new. True when one was pushed."""
        frame = self.camera.read()
        if self.last_stamp is not None and frame.stamp == self.last_stamp:
            return False
        self.last_stamp = frame.stamp
        state = self.head.state()
        base = self.where.pose()
        from vexm_bt.vision.geometry import CameraPose

        eye_b, fwd_b, up_b = camera_pose((0.0, 0.0, 0.0), state.pan, state.tilt)
        k = frame.intrinsics
        det = self.stream.push(frame.rgb, frame.depth, CameraPose(k.fx, k.fy, k.cx, k.cy, eye_b, fwd_b, up_b))
        eye, fwd, up = camera_pose(base, state.pan, state.tilt)
        best: dict[str, tuple[float, Sequence[float]]] = {}
        for box, cls, score in zip(det.boxes, det.classes, det.scores):
            if score >= MIN_SCORE and score > best.get(cls, (0.0, ()))[0]:
                best[cls] = (float(score), box)
        for cls, (_, box) in best.items():
            point = box_point(frame, box, eye, fwd, up)
            if point is not None:
                self.poses.poses[cls] = point
        self.poses._stamp = time.monotonic()
        return True

    def look(self, atoms: Sequence[Atom]) -> GoalHandle:
        return FillBuffer(self, tuple(atoms))

    def sense(self, atoms: Sequence[Atom]) -> list[float]:
        missing = [a for a in atoms if a not in self.last]
        if missing:
            if not self.stream.frames:
                self.push_frame()
            self.last.update(self.stream.open_channel(missing).V)
        return [float(self.last.get(a, 0.0)) for a in atoms]

    def target_probability(self, target: str) -> float:
        self.stream.reset()
        self.push_frame()
        atom = Atom("found", ("robot", target))
        self.last = dict(self.stream.open_channel([atom]).V)
        return float(self.last.get(atom, 0.0))


class FillBuffer(GoalHandle):
    """A check's look: L new frames into the buffer, then the channel for its atoms."""

    def __init__(self, checks: VisionChecks, atoms: tuple[Atom, ...]):
        super().__init__("fill the frame buffer")
        self.checks, self.atoms = checks, atoms
        checks.new_state()
        self.deadline = time.monotonic() + FRAME_TIMEOUT

    def _poll(self) -> None:
        c = self.checks
        try:
            c.push_frame()
        except Exception as exc:  # a camera with no frame: the check answers from what it has
            self.fail(f"camera: {exc}")
            return
        if len(c.stream.frames) >= c.stream.buffer:
            c.last = dict(c.stream.open_channel(self.atoms).V)
            self.succeed()
        elif time.monotonic() > self.deadline:
            self.fail(f"only {len(c.stream.frames)} new frames in {FRAME_TIMEOUT} s")
