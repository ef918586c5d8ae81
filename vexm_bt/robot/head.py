"""The head's camera from the pan-tilt angles, and pixels back to the world: the geometry of seeing on the robot.

``camera_pose(pose, pan, tilt)`` is where the Xtion is and where it looks (world frame), from the
base's pose and the PTU's angles through the head's kinematics (:mod:`vexm_bt.robot.body`), as the
simulator's body puts it. ``back_project`` turns a box of a depth frame into the world point it
shows (the median depth in the box's middle), and :class:`BoxPerception` keeps item and person
poses so from a detector's boxes: the visual stream's boxes back-projected on depth.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from vexm_bt.drivers.base import Camera, Frame, Intrinsics, PanTilt
from vexm_bt.robot.body import CAMERA_OFFSET, PAN_MOUNT, TILT_HEIGHT, head_angles, to_base, to_world
from vexm_bt.robot.poses import Perception

EYE_AHEAD = 0.02  # m: the optical centre ahead of the camera link's origin


def camera_pose(pose: Sequence[float], pan: float, tilt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eye, forward and up unit vectors of the camera in the world, for a base at ``pose`` and the head at (pan, tilt)."""
    x, y, yaw = pose
    heading = yaw + pan
    ch, sh, ct, st = math.cos(heading), math.sin(heading), math.cos(tilt), math.sin(tilt)
    fwd = np.array([ch * ct, sh * ct, st])  # tilt up is positive
    up = np.array([-ch * st, -sh * st, ct])
    pan_base = to_world(pose, PAN_MOUNT)
    ox, oz = CAMERA_OFFSET[0] + EYE_AHEAD, CAMERA_OFFSET[2]  # the eye in the tilt frame (x along the optical axis, z up)
    eye = pan_base + np.array([0.0, 0.0, TILT_HEIGHT]) + ox * fwd + oz * up
    return eye, fwd, up


def seen_over_walls(inner, pose: Sequence[float], point: Sequence[float], margin: float = 0.01) -> bool:
    """Whether the camera of a robot at ``pose``, aimed at ``point`` inside an open box, sees it over the walls.

    ``inner``: the box's inside as the map has it (its floor rectangle, bottom and top heights). The line of sight
    must come down through the opening: where it crosses the walls' top it lies inside the rectangle (by
    ``margin``). A point above the walls is always seen.
    """
    rect, _bottom, top = inner
    point = np.asarray(point, dtype=float)
    if point[2] >= top:
        return True
    eye, _, _ = camera_pose(pose, *head_angles(to_base(pose, point)))
    if eye[2] <= top:
        return False
    at_top = eye + (eye[2] - top) / (eye[2] - point[2]) * (point - eye)
    return rect.contains(float(at_top[0]), float(at_top[1]), -margin)


def back_project(u: float, v: float, depth: float, k: Intrinsics, eye, fwd, up) -> np.ndarray:
    """The world point at pixel (u, v) with ``depth`` metres along the optical axis."""
    fwd, up = np.asarray(fwd, dtype=float), np.asarray(up, dtype=float)
    right = np.cross(fwd, up)
    return np.asarray(eye, dtype=float) + depth * (fwd + (u - k.cx) / k.fx * right - (v - k.cy) / k.fy * up)


def box_point(frame: Frame, box: Sequence[float], eye, fwd, up, core: float = 0.5) -> np.ndarray | None:
    """The world point a box (x0, y0, x1, y1 pixels) shows: the median valid depth in its middle ``core`` share."""
    x0, y0, x1, y1 = box
    cx, cy, hw, hh = (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) * core / 2, (y1 - y0) * core / 2
    h, w = frame.depth.shape
    patch = frame.depth[max(0, int(cy - hh)):min(h, int(cy + hh) + 1), max(0, int(cx - hw)):min(w, int(cx + hw) + 1)]
    valid = patch[(patch > 0) & np.isfinite(patch)]
    if valid.size == 0:
        return None
    return back_project(cx, cy, float(np.median(valid)), frame.intrinsics, eye, fwd, up)


Detector = Callable[[Frame], dict[str, Sequence[float]]]  # frame -> {name: box (x0, y0, x1, y1)}


class BoxPerception(Perception):
    """Poses from a detector's boxes on the camera's frames, back-projected on depth (no atoms: checks need more).

    ``update()`` reads a frame, runs the detector and moves each detected thing to where its box
    shows it; things not detected keep where they were last seen.
    """

    def __init__(self, camera: Camera, head: PanTilt, pose: Callable[[], Sequence[float]], detect: Detector):
        self.camera, self.head, self.pose_of_base, self.detect = camera, head, pose, detect
        self.poses: dict[str, np.ndarray] = {}
        self.seen_now: set[str] = set()
        self._stamp: float | None = None

    def update(self) -> set[str]:
        frame = self.camera.read()
        state = self.head.state()
        eye, fwd, up = camera_pose(self.pose_of_base(), state.pan, state.tilt)
        self.seen_now = set()
        for name, box in self.detect(frame).items():
            point = box_point(frame, box, eye, fwd, up)
            if point is not None:
                self.poses[name] = point
                self.seen_now.add(name)
        self._stamp = time.monotonic()
        return self.seen_now

    def pose(self, name: str) -> np.ndarray | None:
        return self.poses.get(name)

    def stamp(self) -> float | None:
        return self._stamp
