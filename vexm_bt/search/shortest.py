"""The shortest egocentric path to a view of the target, by breadth-first search in the box model.

The denominator of SPL (success weighted by path length): from a search's first state, the
fewest of the environment's actions (:data:`vexm_bt.search.env.ACTIONS` with their fixed
quantities) after which the target is in view with at least ``min_pixels``, as the search
environment's camera sees it. No detection noise: this is the path an oracle would take.
"""

from __future__ import annotations

from vexm_bt.search.camera import BoxSet, CameraModel, sees
from vexm_bt.search.env import ACTIONS, Motion, apply_action
from vexm_bt.search.scene import Scene

MAX_STATES = 60_000  # states expanded before giving up (about a minute of ray casting)


def _key(pose, head) -> tuple:
    return tuple(round(v, 4) for v in (*pose, *head))


def shortest_path(scene: Scene, pose: tuple[float, float, float], head: tuple[float, float], target: str, *,
                  camera: CameraModel | None = None, motion: Motion | None = None, min_pixels: float = 30.0,
                  floor: bool = True, limit: int = 30, max_states: int = MAX_STATES) -> list[int] | None:
    """The fewest actions (indices into ACTIONS) from (pose, head) to a view of ``target``; [] when it is in view
    already, None when no path of at most ``limit`` actions was found (or ``max_states`` were expanded)."""
    camera, motion = camera or CameraModel(), motion or Motion()
    boxes = BoxSet.of(scene.things)
    extent = scene.floor_extent if floor else None

    def in_view(p, h) -> bool:
        return sees(boxes, camera, p, h, target, min_pixels, extent)

    frontier: list[tuple[tuple, tuple, list[int]]] = [(tuple(pose), tuple(head), [])]
    visited = {_key(pose, head)}
    for depth in range(limit + 1):
        for p, h, actions in frontier:
            if in_view(p, h):
                return actions
        if depth == limit or len(visited) > max_states:
            return None
        nxt = []
        for p, h, actions in frontier:
            for action in range(len(ACTIONS)):
                np_, nh, moved = apply_action(scene, p, h, action, motion)
                k = _key(np_, nh)
                if moved and k not in visited:
                    visited.add(k)
                    nxt.append((np_, nh, [*actions, action]))
        frontier = nxt
    return None
