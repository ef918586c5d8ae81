"""The learned search's box model of the lab's fixed furniture, from a robot's map file.

The policy's observation draws the furniture and the floor as its environment does: boxes seen from
the base's pose with the head's angles (:mod:`vexm_bt.search.camera`). In the simulator the boxes come
from the layout's parts (:func:`vexm_bt.search.scene.build_scene`); a robot has only its map, so each
mapped landmark the detector knows becomes one solid box, its footprint up to its height, and the
floor reaches as far as the map's walls. A table's legs and a shelf's boards are lost; the boxes the
map gives agree with the layout's on most of what the map draws (tests/test_map_boxes.py measures it).
"""

from __future__ import annotations

import numpy as np

from vexm_bt.robot.lab_map import LabMap
from vexm_bt.search.scene import Thing
from vexm_bt.vision.mental_map import CLASSES


def map_things(lab_map: LabMap) -> dict[str, Thing]:
    """The map's landmarks of a class the mental map draws (not the floor, not the person, who moves), one box each."""
    out = {}
    for name, mark in lab_map.landmarks.items():
        if name == "floor" or name not in CLASSES:
            continue
        x, y, yaw = mark.pose
        h = float(mark.height)
        box = np.array([[x, y, h / 2, mark.half[0], mark.half[1], h / 2, yaw]], dtype=float)
        out[name] = Thing(name, name, box, rect=mark.rect)
    return out


def floor_extent(lab_map: LabMap) -> tuple[float, float] | None:
    """The room's half sizes about the map's origin, as the search's floor rays take them: as far as the walls reach
    from it (None without walls: no floor is drawn)."""
    if not lab_map.walls:
        return None
    ends = np.abs(np.asarray(lab_map.walls, dtype=float).reshape(-1, 2))
    return float(ends[:, 0].max()), float(ends[:, 1].max())
