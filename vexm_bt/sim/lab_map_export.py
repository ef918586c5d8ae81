"""The lab's map for a robot that is not the simulator: landmarks, where to stand and look, surfaces, insides.

``vexm sim serve`` writes it beside the robot file it serves (format in docs/robot-map.md). The
frame is the world's, which is also the frame the served Pioneer's odometry reports in (it
starts at ``robot_start``). Everything comes from the seeded layout (:mod:`vexm_bt.sim.layout`):
a landmark's pose and footprint, :meth:`~vexm_bt.sim.layout.Prop.approach_pose`,
:meth:`~vexm_bt.sim.layout.Prop.look_point`, its supports (where things rest), zones (where a
robot puts things), inner box (a container's inside) and whether it has a lid or door.
"""

from __future__ import annotations

import math
from pathlib import Path

import yaml

from vexm_bt.sim.layout import Layout, Prop, Support

FORMAT_VERSION = 1


def _r(value: float, digits: int = 4) -> float:
    return round(float(value), digits)


def _area(support: Support) -> dict:
    rect = support.rect
    return {"centre": [_r(rect.cx), _r(rect.cy)], "half": [_r(rect.hx), _r(rect.hy)], "yaw": _r(rect.yaw), "z": _r(support.z)}


def landmark_entry(prop: Prop) -> dict:
    """One landmark of the map (see docs/robot-map.md)."""
    inner = prop.inner()
    entry = {
        "pose": [_r(prop.x), _r(prop.y), _r(prop.yaw)],
        "half": [_r(h) for h in prop.spec.half],
        "height": _r(prop.spec.height),
        # the floor has no one place to stand at: a robot goes to the thing on it
        "approach": None if prop.name == "floor" else [_r(v) for v in prop.approach_pose()],
        "look": [_r(v) for v in prop.look_point()],
        "supports": [_area(s) for s in prop.supports()],
        "zones": [_area(z) for z in prop.zones()],
        "inner": None,
        "openable": prop.spec.joint is not None,
    }
    closed, half = prop.lid_corners(0.0)
    if len(closed):  # the panel's corners closed and open: the robot samples its mid-plane from them
        entry["panel"] = {"closed": [[_r(v) for v in c] for c in closed],
                          "open": [[_r(v) for v in c] for c in prop.lid_corners(1.0)[0]], "half": _r(half)}
    if inner is not None:
        rect, z0, z1 = inner
        entry["inner"] = {"centre": [_r(rect.cx), _r(rect.cy)], "half": [_r(rect.hx), _r(rect.hy)], "yaw": _r(rect.yaw),
                          "z0": _r(z0), "z1": _r(z1)}
    return entry


def walls(layout: Layout) -> list[list[float]]:
    """The room's walls as the scene builds them (vexm_bt/sim/scene.py): their faces on the room's side, segments
    [x0, y0, x1, y1]; the south wall in two, either side of the doorway."""
    w, d = (v / 2 for v in layout.room["size"])
    door = layout.props["door"]
    left, right = door.x - door.spec.half[0] - 0.05, door.x + door.spec.half[0] + 0.05
    return [[_r(v) for v in seg] for seg in ((-w, d, w, d), (w, -d, w, d), (-w, -d, -w, d), (-w, -d, left, -d), (right, -d, w, -d))]


def lab_map(layout: Layout, person: Prop | None = None) -> dict:
    """The map of a layout as plain data: robot_start, walls, landmarks, person."""
    person = person or layout.props["person"]
    facing = math.atan2(math.sin(person.yaw - math.pi / 2), math.cos(person.yaw - math.pi / 2))  # a prop's front is its -y
    return {
        "robot_start": [_r(v) for v in layout.robot],
        "walls": walls(layout),
        "landmarks": {name: landmark_entry(prop) for name, prop in layout.landmarks().items()},
        "person": {"pose": [_r(person.x), _r(person.y), _r(facing)],
                   "look": [_r(v) for v in person.look_point()],
                   "approach": [_r(v) for v in person.approach_pose()]},
    }


def write_lab_map(layout: Layout, path: str | Path, header: str = "") -> Path:
    """Write the map of ``layout`` as YAML to ``path``; returns the path."""
    path = Path(path)
    lines = [f"# {line}" for line in header.splitlines()] if header else []
    lines.append(f"# the simulated lab's map, format {FORMAT_VERSION} (docs/robot-map.md): world frame = the base's odometry frame")
    text = "\n".join(lines) + "\n" + yaml.safe_dump(lab_map(layout), sort_keys=False, default_flow_style=None, width=140)
    path.write_text(text, encoding="utf-8")
    return path
