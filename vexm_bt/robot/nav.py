"""Paths for the base: the shortest way round the furniture, over a visibility graph of corners."""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence

from vexm_bt.robot.plane import Rect

CLEARANCE = 0.3  # m: the P3-DX's half diagonal plus a little


def plan_path(start: tuple[float, float], goal: tuple[float, float], obstacles: Sequence[Rect], room: Rect,
              clearance: float = CLEARANCE) -> list[tuple[float, float]]:
    """Waypoints from start to goal (the goal last) that keep ``clearance`` from every obstacle.

    Obstacles the start or the goal already stands in are ignored (the robot is allowed to
    leave a tight spot, and approach poses may sit close to neighbouring furniture). With
    no way round, the straight line is returned.
    """
    grown = [r.grown(clearance) for r in obstacles]
    grown = [g for g in grown if not g.contains(*start) and not g.contains(*goal)]
    if not any(g.intersects_segment(start, goal) for g in grown):
        return [goal]
    inner = room.grown(-clearance)
    nodes = [start, goal]
    for g in grown:
        for c in g.grown(0.03).corners():
            if inner.contains(*c) and not any(o.contains(*c) for o in grown):
                nodes.append(c)

    def free(a, b) -> bool:
        return not any(g.intersects_segment(a, b) for g in grown)

    best = {0: 0.0}
    back: dict[int, int] = {}
    queue = [(0.0, 0)]
    while queue:
        cost, i = heapq.heappop(queue)
        if i == 1:
            break
        if cost > best.get(i, math.inf):
            continue
        for j in range(1, len(nodes)):
            if j == i:
                continue
            c = cost + math.dist(nodes[i], nodes[j])
            if c < best.get(j, math.inf) and free(nodes[i], nodes[j]):
                best[j], back[j] = c, i
                heapq.heappush(queue, (c, j))
    if 1 not in back:
        return [goal]
    path, k = [], 1
    while k != 0:
        path.append(nodes[k])
        k = back[k]
    return path[::-1]
