"""What an item's 3-D points say against the robot's map: inside a container's inside, resting on a support.

The visual stream back-projects each segmented object to points in the base frame; the base's
odometry places them in the world, where the map has every container's inside box and every
surface's support rectangle and height (the floor is a support at height 0 over the room). These
are the geometric halves of Inside and On: the relation networks have few views of items in an
open toolbox or lying on the floor to learn from, and the points say it directly. The checks take
the larger of the network's value and p(item) where the points agree, and no more than 1 - p(item) for
Inside where they lie clear of the container (vexm_bt/worlds/sim_vision.py).
"""

from __future__ import annotations

import math

import numpy as np

INNER_MARGIN = 0.03  # m around a container's inside: depth noise and the item's points on the rim
REST_BELOW = 0.03  # m: the median of a resting item's points lies at most this far below its support (noise)
REST_ABOVE = 0.18  # m, and at most this far above it (half the tallest item, and noise)
SUPPORT_MARGIN = 0.03  # m around a support's rectangle
MIN_POINTS = 8  # fewer points say nothing about where the item is
RESTING_QUANTILE = 25  # the percentile of an item's points' heights that tells what it rests on
WALL_CLEAR = 0.015  # m inside a container's walls: their depth noise is not a thing lying inside
LYING_ABOVE = 0.012  # m above a container's floor: what reads higher is a thing lying there (the flattest item is 2 cm)
FLOOR_CELL = 0.04  # m: the side of the cells a container's floor is split into to tell how much of it is seen
FLOOR_SEEN = 0.5  # the share of those cells seen bare from which the container reads empty (an item fills some)
CLEAR_OF_BOX = 0.05  # m around a container's inside within which none of an item's points lie where it is clear of it (a hammer
# lying beside the toolbox came within 9.5 cm of its inside)


def world_points(points: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """Base-frame points (N, 3) in the world, with the base at ``pose`` (x, y, yaw)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    x = pose[0] + c * points[:, 0] - s * points[:, 1]
    y = pose[1] + s * points[:, 0] + c * points[:, 1]
    return np.stack([x, y, points[:, 2]], axis=1)


def base_points(points: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """World points (N, 3) in the frame of a base at ``pose``: the inverse of :func:`world_points`."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = points[:, 0] - pose[0], points[:, 1] - pose[1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, points[:, 2]], axis=1)


def share_in_box(points: np.ndarray, pose: tuple[float, float, float], rect, z0: float, z1: float,
                 margin: float = INNER_MARGIN) -> float:
    """The share of points (N, 3) in the base frame at ``pose`` (x, y, yaw in the world) that lie in the world box
    ``rect`` (a floor rectangle) x [z0, z1], grown by ``margin``."""
    if len(points) == 0:
        return 0.0
    w = world_points(points, pose)
    in_rect = np.array([rect.contains(px, py, margin) for px, py in w[:, :2]])
    return float(np.mean(in_rect & (w[:, 2] >= z0 - margin) & (w[:, 2] <= z1 + margin)))


def clear_of_box(points: np.ndarray, pose: tuple[float, float, float], rect, z0: float, z1: float) -> bool:
    """Whether the item these points are of lies clear of the box (none of them within CLEAR_OF_BOX of it): the
    geometric half of not Inside, told only where enough points say where the item is."""
    return len(points) >= MIN_POINTS and share_in_box(points, pose, rect, z0, z1, CLEAR_OF_BOX) == 0.0


def rests_on(points: np.ndarray, pose: tuple[float, float, float], supports, min_points: int = MIN_POINTS) -> bool:
    """Whether the item these points are of rests on one of ``supports`` (each a ``rect`` and a height ``z``): the
    points' median lies over the rectangle, and their lower quartile's height between a little below the support's
    and half an item above it (not the median's: a spray bottle standing on the floor, its box cut off by the image's
    bottom edge, showed its top half only, its median 0.19 m up)."""
    if len(points) < min_points:
        return False
    w = world_points(points, pose)
    mx, my, _ = np.median(w, axis=0)
    mz = np.percentile(w[:, 2], RESTING_QUANTILE)
    return any(sup.rect.contains(float(mx), float(my), SUPPORT_MARGIN) and sup.z - REST_BELOW <= mz <= sup.z + REST_ABOVE
               for sup in supports)


def distance_to(points: np.ndarray, pose: tuple[float, float, float], xy: tuple[float, float],
                min_points: int = MIN_POINTS) -> float:
    """The floor distance from ``xy`` to the median of the points in the world (inf with too few points)."""
    if len(points) < min_points:
        return math.inf
    mx, my, _ = np.median(world_points(points, pose), axis=0)
    return math.hypot(float(mx) - xy[0], float(my) - xy[1])


def _inside_floor(points: np.ndarray, pose: tuple[float, float, float], rect, z0: float, z1: float):
    """World points of ``points`` clear of the inside's walls; which of them lie on its floor and which stand above it."""
    w = world_points(points, pose)
    lx, ly = rect.to_local(w[:, 0], w[:, 1])  # elementwise on arrays
    inside = (np.abs(lx) <= rect.hx - WALL_CLEAR) & (np.abs(ly) <= rect.hy - WALL_CLEAR)
    floor = inside & (np.abs(w[:, 2] - z0) < LYING_ABOVE)
    lying = inside & (w[:, 2] >= z0 + LYING_ABOVE) & (w[:, 2] <= z1)
    return w, lx, ly, floor, lying


def lying_inside(points: np.ndarray, pose: tuple[float, float, float], rect, z0: float, z1: float,
                 near: tuple[float, float], reach: float) -> int:
    """How many of the base-frame ``points`` (a depth image's, at base ``pose``) stand on the floor of the container
    inside ``rect`` x [z0, z1] within ``reach`` of ``near`` (x, y): clear of its walls, above its floor by LYING_ABOVE
    and below its rim. A count of something there, whatever it is; the detector may miss it (a hammer at the
    image's edge in a toolbox)."""
    if len(points) == 0:
        return 0
    w, _, _, _, lying = _inside_floor(points, pose, rect, z0, z1)
    close = np.hypot(w[:, 0] - near[0], w[:, 1] - near[1]) <= reach
    return int(np.count_nonzero(lying & close))


def empty_probability(points: np.ndarray, pose: tuple[float, float, float], rect, z0: float, z1: float,
                      min_lying: int, sure: float) -> float | None:
    """P(empty) of the container inside ``rect`` x [z0, z1] from a depth image's base-frame ``points``: ``1 - sure``
    where ``min_lying`` of them stand on its floor (something lies there, whatever the detector calls it), ``sure``
    where none does and the depth shows FLOOR_SEEN of its floor's cells (FLOOR_CELL square) bare, None where it shows
    too little of the inside to say (a closed lid, the walls in the way, the box out of view). The detector misses a
    toolbox seen in part (AP 0.66), and the relation network then reads it neither empty nor full."""
    if len(points) == 0:
        return None
    _, lx, ly, floor, lying = _inside_floor(points, pose, rect, z0, z1)
    if np.count_nonzero(lying) >= min_lying:
        return 1.0 - sure
    nx, ny = max(1, int(2 * rect.hx / FLOOR_CELL)), max(1, int(2 * rect.hy / FLOOR_CELL))
    ix = np.clip(((lx[floor] + rect.hx) / (2 * rect.hx) * nx).astype(int), 0, nx - 1)
    iy = np.clip(((ly[floor] + rect.hy) / (2 * rect.hy) * ny).astype(int), 0, ny - 1)
    seen = len(set(zip(ix.tolist(), iy.tolist()))) / (nx * ny)
    return sure if seen >= FLOOR_SEEN else None

