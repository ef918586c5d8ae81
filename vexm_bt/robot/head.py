"""The head's camera from the pan-tilt angles, and pixels back to the world: the geometry of seeing on the robot.

``camera_pose(pose, pan, tilt)`` is where the Xtion is and where it looks (world frame), from the
base's pose and the PTU's angles through the head's kinematics (:mod:`vexm_bt.robot.body`), as the
simulator's body puts it. Pixels go back to the world in the visual stream (vexm_bt/vision/geometry.py),
which places what the vision checks see (vexm_bt/worlds/sim_vision.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from vexm_bt.robot.body import CAMERA_OFFSET, PAN_MOUNT, TILT_HEIGHT, head_angles, to_base, to_world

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
