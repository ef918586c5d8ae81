"""Where the robot stands to reach a point: the stance search the simulator's actions and the robot's skills share.

A stance is a base pose (x, y, yaw) facing the point, standing off it by what the arm reaches
at a table's height first; where none of those will do (the floor is reached only nearer in,
furniture or a wall in the way), a closer-meshed ring of nearer stances. The caller says
which stances are allowed (free of furniture, the hand reaches the point from there).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from vexm_bt.robot.body import HALF_LENGTH, HALF_WIDTH, SHOULDER
from vexm_bt.robot.plane import Rect, rect_overlap, wrap

STEP_CLOSER = 1.0  # m: how far a grasp may move the base to reach (further is the approach action's job)
# (standoffs from the point, headings round it): the table-height ring first, then a finer, nearer one
RINGS: tuple[tuple[tuple[float, ...], int], ...] = (((0.5, 0.6, 0.42), 16), ((0.5, 0.42, 0.34, 0.27), 36))
TURN_COST = 0.2  # m of driving one radian of turning is worth


def nearest_stance(point: Sequence[float], pose: Sequence[float], allowed: Callable[[float, float, float], bool],
                   max_move: float = STEP_CLOSER, rings=RINGS) -> tuple[float, float, float] | None:
    """The cheapest allowed stance at most ``max_move`` from ``pose`` from which the hand may reach ``point``."""
    for dists, headings in rings:
        best, best_cost = None, math.inf
        for dist in dists:
            for k in range(headings):
                a = 2 * math.pi * k / headings
                x = point[0] - (dist + SHOULDER[0]) * math.cos(a)
                y = point[1] - (dist + SHOULDER[0]) * math.sin(a)
                move = math.hypot(x - pose[0], y - pose[1])
                cost = move + TURN_COST * abs(wrap(a - pose[2]))
                if move > max_move or cost >= best_cost:
                    continue
                if not allowed(x, y, a):
                    continue
                best, best_cost = (x, y, a), cost
        if best is not None:
            return best
    return None


def stance_cost(stance: Sequence[float], pose: Sequence[float]) -> float:
    return math.hypot(stance[0] - pose[0], stance[1] - pose[1]) + TURN_COST * abs(wrap(stance[2] - pose[2]))


def footprint_free(x: float, y: float, yaw: float, obstacles: Sequence[Rect], room: Rect | None) -> bool:
    """Whether the robot can stand there: inside the room (when known), clear of the obstacles."""
    fp = Rect(x, y, HALF_LENGTH + 0.03, HALF_WIDTH + 0.03, yaw)
    if room is not None:
        inner = room.grown(-0.05)
        if not all(inner.contains(cx, cy) for cx, cy in fp.corners()):
            return False
    return not any(rect_overlap(fp, o) for o in obstacles)
