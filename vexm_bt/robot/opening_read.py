"""Whether a lid or door is open, from the depth image against the map's two poses of its panel.

The map knows where a container's lid (or a door's panel) lies when it is closed and when it is
open: two sets of points on the panel's mid-plane. Seen from the camera, a panel that is there
shows its depth at those pixels; one that is not lets the camera see past it (the toolbox's inside
below a lid that is open, the wall behind a lid that is closed). Each sampled point in view votes:
the depth matches (that pose is there), reads further (that pose is not), or reads nearer
(something in front: no vote). The relation network's Clear read a closed toolbox open at 0.83
from a stance 0.3 m short of its approach, and the dispose that followed dropped the item on the lid.
"""

from __future__ import annotations

import math

import numpy as np

DEPTH_TOLERANCE = 0.03  # m beyond the panel's half thickness: the sensor's noise at a metre or two
MIN_VOTES = 12  # fewer sampled points in view say nothing
SURE = 0.98  # the most a count of votes says: a panel seen wholly one way still leaves the models their doubt


def base_frame(points: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """World points (N, 3) in the frame of a base at ``pose`` (x, y, yaw)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = points[:, 0] - pose[0], points[:, 1] - pose[1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, points[:, 2]], axis=1)


def depth_votes(points: np.ndarray, half: float, depth: np.ndarray, camera,
                depth_range: tuple[float, float]) -> tuple[int, int]:
    """(matching, seen past) of base-frame ``points`` on a panel ``half`` thick, in the axial ``depth`` image seen by
    ``camera`` (a vision.geometry.CameraPose: intrinsics and eye, forward, right, up in the base frame)."""
    rel = points - camera.eye
    d = rel @ camera.forward
    ahead = d > 1e-6
    rel, d = rel[ahead], d[ahead]
    u = np.floor(rel @ camera.right * camera.fx / d + camera.cx).astype(int)
    v = np.floor(-(rel @ camera.up) * camera.fy / d + camera.cy).astype(int)
    h, w = depth.shape
    keep = (u >= 0) & (u < w) & (v >= 0) & (v < h) & (d >= depth_range[0]) & (d <= depth_range[1])
    measured, expected = depth[v[keep], u[keep]], d[keep]
    read = measured > 0
    tol = half + DEPTH_TOLERANCE
    match = read & (np.abs(measured - expected) <= tol)
    past = read & (measured > expected + tol)
    return int(match.sum()), int(past.sum())


def open_probability(open_points: np.ndarray, closed_points: np.ndarray, half: float, depth: np.ndarray, camera,
                     base_pose: tuple[float, float, float], depth_range: tuple[float, float]) -> float | None:
    """P(open) from the votes of the panel's open and closed poses (world points), or None with too few in view."""
    open_match, open_past = depth_votes(base_frame(open_points, base_pose), half, depth, camera, depth_range)
    closed_match, closed_past = depth_votes(base_frame(closed_points, base_pose), half, depth, camera, depth_range)
    for_open, for_closed = open_match + closed_past, closed_match + open_past
    if for_open + for_closed < MIN_VOTES:
        return None
    return float(np.clip(for_open / (for_open + for_closed), 1.0 - SURE, SURE))
