"""Compound bodies from boxes, cylinders and spheres, each part with its own colour."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

Vec3 = tuple[float, float, float]
RGBA = tuple[float, float, float, float]

# pybullet's shared-memory API caps a compound shape at 16 children
MAX_PARTS = 16


@dataclasses.dataclass(frozen=True)
class Part:
    """One primitive of a body, posed in the body's (or link's) frame."""

    shape: str  # "box" | "cylinder" | "sphere"
    size: tuple[float, ...]  # box: half extents; cylinder: (radius, length); sphere: (radius,)
    pos: Vec3 = (0.0, 0.0, 0.0)
    rpy: Vec3 = (0.0, 0.0, 0.0)
    rgba: RGBA = (0.6, 0.6, 0.6, 1.0)
    collide: bool = True


def box(half: Sequence[float], pos: Sequence[float], rgba: Sequence[float], rpy: Sequence[float] = (0, 0, 0), collide: bool = True) -> Part:
    return Part("box", tuple(half), tuple(pos), tuple(rpy), _rgba(rgba), collide)


def cyl(radius: float, length: float, pos: Sequence[float], rgba: Sequence[float], rpy: Sequence[float] = (0, 0, 0), collide: bool = True) -> Part:
    """A cylinder along its local z axis (tilt it with ``rpy``)."""
    return Part("cylinder", (radius, length), tuple(pos), tuple(rpy), _rgba(rgba), collide)


def sphere(radius: float, pos: Sequence[float], rgba: Sequence[float], collide: bool = True) -> Part:
    return Part("sphere", (radius,), tuple(pos), (0.0, 0.0, 0.0), _rgba(rgba), collide)


def _rgba(c: Sequence[float]) -> RGBA:
    c = tuple(float(v) for v in c)
    return c if len(c) == 4 else (*c, 1.0)  # type: ignore[return-value]


def euler_quat(rpy: Sequence[float]) -> tuple[float, float, float, float]:
    """(x, y, z, w) of roll, pitch, yaw about fixed x, y, z (pybullet's getQuaternionFromEuler, without pybullet)."""
    cr, sr = math.cos(rpy[0] / 2), math.sin(rpy[0] / 2)
    cp, sp = math.cos(rpy[1] / 2), math.sin(rpy[1] / 2)
    cy, sy = math.cos(rpy[2] / 2), math.sin(rpy[2] / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def euler_matrix(rpy: Sequence[float]) -> list[list[float]]:
    """The rotation matrix (rows) of :func:`euler_quat`: Rz(yaw) Ry(pitch) Rx(roll)."""
    x, y, z, w = euler_quat(rpy)
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]


def _arrays(parts: Sequence[Part]) -> dict:
    from vexm_bt.sim.bullet import pybullet  # building bodies needs it; describing them does not

    geom = {"box": pybullet.GEOM_BOX, "cylinder": pybullet.GEOM_CYLINDER, "sphere": pybullet.GEOM_SPHERE}
    kw: dict = {"shapeTypes": [], "halfExtents": [], "radii": [], "lengths": [], "pos": [], "orn": []}
    for part in parts:
        kw["shapeTypes"].append(geom[part.shape])
        kw["halfExtents"].append(list(part.size) if part.shape == "box" else [0.0, 0.0, 0.0])
        kw["radii"].append(part.size[0] if part.shape != "box" else 0.0)
        kw["lengths"].append(part.size[1] if part.shape == "cylinder" else 0.0)
        kw["pos"].append(list(part.pos))
        kw["orn"].append(list(euler_quat(part.rpy)))
    return kw


def shape_ids(pb, parts: Sequence[Part]) -> tuple[int, int]:
    """Create (collision, visual) shape ids for a list of parts; -1 where there is none."""
    if len(parts) > MAX_PARTS:
        raise ValueError(f"{len(parts)} parts; pybullet allows at most {MAX_PARTS} per body or link")
    if not parts:
        return -1, -1
    solid = [q for q in parts if q.collide]
    col = -1
    if solid:
        a = _arrays(solid)
        col = pb.createCollisionShapeArray(a["shapeTypes"], radii=a["radii"], halfExtents=a["halfExtents"], lengths=a["lengths"],
                                           collisionFramePositions=a["pos"], collisionFrameOrientations=a["orn"])
    a = _arrays(parts)
    vis = pb.createVisualShapeArray(a["shapeTypes"], radii=a["radii"], halfExtents=a["halfExtents"], lengths=a["lengths"],
                                    visualFramePositions=a["pos"], visualFrameOrientations=a["orn"])
    return col, vis


def paint(pb, body: int, link: int, parts: Sequence[Part]) -> None:
    """Give every part of a body or link its own colour (the array API takes one colour)."""
    for k, part in enumerate(parts):
        pb.changeVisualShape(body, link, shapeIndex=k, rgbaColor=list(part.rgba))


def build_body(pb, parts: Sequence[Part], pos: Sequence[float], orn: Sequence[float] = (0, 0, 0, 1), mass: float = 0.0) -> int:
    """A single rigid body made of ``parts``; mass 0 makes it static."""
    col, vis = shape_ids(pb, parts)
    body = pb.createMultiBody(mass, col, vis, list(pos), list(orn))
    paint(pb, body, -1, parts)
    return body


@dataclasses.dataclass
class LinkSpec:
    """A link of an articulated static body: its parts and the joint to its parent."""

    name: str
    parent: int  # index of the parent link, -1 for the base
    parts: list[Part]
    joint: str = "revolute"  # "revolute" | "fixed"
    pos: Vec3 = (0.0, 0.0, 0.0)  # joint origin in the parent's frame
    axis: Vec3 = (0.0, 0.0, 1.0)


def build_articulated(pb, base_parts: Sequence[Part], links: Sequence[LinkSpec], pos: Sequence[float], orn: Sequence[float] = (0, 0, 0, 1)) -> int:
    """A static articulated body (all masses 0): joints move only when reset, never by physics."""
    from vexm_bt.sim.bullet import pybullet

    base_col, base_vis = shape_ids(pb, base_parts)
    ids = [shape_ids(pb, link.parts) for link in links]
    n = len(links)
    body = pb.createMultiBody(
        0.0, base_col, base_vis, list(pos), list(orn),
        linkMasses=[0.0] * n,
        linkCollisionShapeIndices=[c for c, _ in ids],
        linkVisualShapeIndices=[v for _, v in ids],
        linkPositions=[list(link.pos) for link in links],
        linkOrientations=[[0, 0, 0, 1]] * n,
        linkInertialFramePositions=[[0, 0, 0]] * n,
        linkInertialFrameOrientations=[[0, 0, 0, 1]] * n,
        linkParentIndices=[link.parent + 1 for link in links],  # pybullet counts the base as 0
        linkJointTypes=[{"revolute": pybullet.JOINT_REVOLUTE, "fixed": pybullet.JOINT_FIXED}[link.joint] for link in links],
        linkJointAxis=[list(link.axis) for link in links],
    )
    paint(pb, body, -1, base_parts)
    for i, link in enumerate(links):
        paint(pb, body, i, link.parts)
    return body


def parts_extent(parts: Sequence[Part]) -> tuple[float, float, float, float, float, float]:
    """Axis-aligned bounds (xmin, ymin, zmin, xmax, ymax, zmax) of parts in their frame."""
    lo, hi = [1e9] * 3, [-1e9] * 3
    for part in parts:
        if part.shape == "box":
            half = part.size
        elif part.shape == "cylinder":
            half = (part.size[0], part.size[0], part.size[1] / 2)
        else:
            half = (part.size[0],) * 3
        rot = euler_matrix(part.rpy)
        for i in range(3):
            reach = sum(abs(rot[i][j]) * half[j] for j in range(3))
            lo[i] = min(lo[i], part.pos[i] - reach)
            hi[i] = max(hi[i], part.pos[i] + reach)
    return (*lo, *hi)  # type: ignore[return-value]
