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

import numpy as np

from vexm_bt.robot.map_reads import base_points

DEPTH_TOLERANCE = 0.03  # m beyond the panel's half thickness: the sensor's noise at a metre or two
MIN_VOTES = 12  # fewer sampled points in view say nothing
SURE = 0.98  # the most a count of votes says: a panel seen wholly one way still leaves the models their doubt


def depth_votes(points: np.ndarray, half: float, depth: np.ndarray, camera,
                depth_range: tuple[float, float]) -> tuple[int, int]:
    """(matching, seen past) of base-frame ``points`` on a panel ``half`` thick, in the axial ``depth`` image seen by
    ``camera`` (a vision.geometry.CameraPose: intrinsics and eye, forward, right, up in the base frame)."""
    uc, vc, d = camera.project_points(points)
    ahead = d > 1e-6
    u, v, d = np.floor(uc[ahead] + 0.5).astype(int), np.floor(vc[ahead] + 0.5).astype(int), d[ahead]  # the pixels hit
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
    open_match, open_past = depth_votes(base_points(open_points, base_pose), half, depth, camera, depth_range)
    closed_match, closed_past = depth_votes(base_points(closed_points, base_pose), half, depth, camera, depth_range)
    for_open, for_closed = open_match + closed_past, closed_match + open_past
    if for_open + for_closed < MIN_VOTES:
        return None
    return float(np.clip(for_open / (for_open + for_closed), 1.0 - SURE, SURE))
