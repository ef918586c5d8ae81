"""The head camera as the search environment models it: a pinhole on the pan-tilt, ray-cast against boxes.

Each thing's boxes are projected to an image box; a grid of rays through that box is cast
against every box in front of the camera, and the share of rays whose first hit is the
thing itself, within the sensor's depth range, gives its visible pixels: occlusion by
nearer boxes, approximately. The detection box is the extent of those rays.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from vexm_bt.robot.head import camera_pose
from vexm_bt.robot.xtion import XTION

NEAR = 0.1  # m: corners nearer the image plane than this cannot be projected

# unit-cube corners, for a box's eight vertices
_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)


@dataclasses.dataclass(frozen=True)
class CameraModel:
    """The Xtion on the PTU: resolution of the reference image, field of view and depth range."""

    width: int = XTION.width
    height: int = XTION.height
    hfov: float = XTION.hfov  # degrees
    vfov: float = XTION.vfov
    min_depth: float = XTION.min_depth  # m: the sensor reads nothing nearer or further
    max_depth: float = XTION.max_depth
    samples: int = 7  # rays per side of each thing's image box

    @property
    def fx(self) -> float:
        return self.width / (2 * math.tan(math.radians(self.hfov) / 2))

    @property
    def fy(self) -> float:
        return self.height / (2 * math.tan(math.radians(self.vfov) / 2))


@dataclasses.dataclass(frozen=True)
class Seen:
    """A thing in view, from ground truth: its image box, visible pixels and mean depth of its visible rays."""

    name: str
    box: tuple[float, float, float, float]
    pixels: float
    depth: float
    patch: np.ndarray | None = None  # depth over the box where known (the floor's), 0 where not the thing's


@dataclasses.dataclass
class BoxSet:
    """All boxes of a scene in flat arrays, grouped by thing (boxes of a thing are contiguous)."""

    names: list[str]
    boxes: np.ndarray  # (N, 7): cx, cy, cz, hx, hy, hz, yaw
    owner: np.ndarray  # (N,) index into names
    starts: np.ndarray  # (T,) first row of each thing
    corners: np.ndarray  # (N, 8, 3) world vertices

    @classmethod
    def of(cls, things: dict) -> BoxSet:
        names, rows, owner, starts = [], [], [], []
        for name, thing in things.items():
            if len(thing.boxes) == 0:
                continue
            names.append(name)
            starts.append(len(rows))
            rows.extend(thing.boxes.tolist())
            owner.extend([len(names) - 1] * len(thing.boxes))
        boxes = np.array(rows, dtype=float).reshape(-1, 7)
        c, s = np.cos(boxes[:, 6]), np.sin(boxes[:, 6])
        local = _CORNERS[None] * boxes[:, None, 3:6]
        corners = np.empty_like(local)
        corners[..., 0] = boxes[:, None, 0] + c[:, None] * local[..., 0] - s[:, None] * local[..., 1]
        corners[..., 1] = boxes[:, None, 1] + s[:, None] * local[..., 0] + c[:, None] * local[..., 1]
        corners[..., 2] = boxes[:, None, 2] + local[..., 2]
        return cls(names, boxes, np.array(owner, dtype=int), np.array(starts, dtype=int), corners)


def camera_frame(
    x: float, y: float, yaw: float, pan: float, tilt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Eye, forward, right and down vectors of the camera for a base pose and head angles (positive tilt looks up):
    the robot's head kinematics (:func:`vexm_bt.robot.head.camera_pose`), which the simulator's body shares."""
    eye, forward, up = camera_pose((x, y, yaw), pan, tilt)
    return eye, forward, np.cross(forward, up), -up


FLOOR_GRID = (8, 6)  # rays across the whole image that look for the floor


def _first_hits(eye: np.ndarray, dirs: np.ndarray, bx: np.ndarray, own: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each ray, the depth of its first box hit (inf if none) and the owner of that box (-1)."""
    if len(bx) == 0:
        return np.full(len(dirs), np.inf), np.full(len(dirs), -1)
    c, s = np.cos(bx[:, 6]), np.sin(bx[:, 6])
    p = eye[None] - bx[:, :3]
    px, py, pz = c * p[:, 0] + s * p[:, 1], -s * p[:, 0] + c * p[:, 1], p[:, 2]
    dx = np.outer(dirs[:, 0], c) + np.outer(dirs[:, 1], s)
    dy = -np.outer(dirs[:, 0], s) + np.outer(dirs[:, 1], c)
    dz = np.broadcast_to(dirs[:, 2:3], dx.shape)
    tnear = np.full(dx.shape, -np.inf)
    tfar = np.full(dx.shape, np.inf)
    # slabs in each box's own frame (boxes turn about z only)
    for d, o, h in ((dx, px, bx[:, 3]), (dy, py, bx[:, 4]), (dz, pz, bx[:, 5])):
        d = np.where(np.abs(d) < 1e-12, 1e-12, d)
        t1, t2 = (-h - o) / d, (h - o) / d
        tnear = np.maximum(tnear, np.minimum(t1, t2))
        tfar = np.minimum(tfar, np.maximum(t1, t2))
    hit = tfar >= np.maximum(tnear, 0.0)
    t = np.where(hit, np.maximum(tnear, 0.0), np.inf)
    first = t.argmin(axis=1)
    tfirst = t[np.arange(len(first)), first]
    return tfirst, np.where(np.isfinite(tfirst), own[first], -1)


def _rays(camera: CameraModel, fwd, right, down, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    # a ray's depth along the optical axis is its parameter t, since dir . fwd = 1
    a = (u.ravel() - camera.width / 2) / camera.fx
    b = (v.ravel() - camera.height / 2) / camera.fy
    return fwd[None] + a[:, None] * right[None] + b[:, None] * down[None]


def look(
    boxes: BoxSet,
    camera: CameraModel,
    x: float,
    y: float,
    yaw: float,
    pan: float,
    tilt: float,
    floor: tuple[float, float] | None = None,
) -> list[Seen]:
    """Everything in view from this pose with at least one visible ray, nearest first.

    With ``floor`` (the room's half sizes, the room centred at the origin) the visible
    floor is reported too, as a thing named "floor".
    """
    eye, fwd, right, down = camera_frame(x, y, yaw, pan, tilt)
    rel = boxes.corners - eye
    z = rel @ fwd  # (N, 8)
    zc = np.maximum(z, NEAR)
    u = camera.width / 2 + camera.fx * (rel @ right) / zc
    v = camera.height / 2 + camera.fy * (rel @ down) / zc
    behind = (z < NEAR).any(axis=1)
    st = boxes.starts
    zmin = np.minimum.reduceat(z.min(axis=1), st)
    zmax = np.maximum.reduceat(z.max(axis=1), st)
    umin, umax = np.minimum.reduceat(u.min(axis=1), st), np.maximum.reduceat(u.max(axis=1), st)
    vmin, vmax = np.minimum.reduceat(v.min(axis=1), st), np.maximum.reduceat(v.max(axis=1), st)
    partial = np.maximum.reduceat(behind.astype(int), st) > 0
    # a thing reaching behind the image plane projects without bound: search the whole image for it
    umin[partial], vmin[partial] = 0.0, 0.0
    umax[partial], vmax[partial] = camera.width, camera.height
    x0, y0 = np.minimum(np.maximum(umin, 0), camera.width), np.minimum(np.maximum(vmin, 0), camera.height)
    x1, y1 = np.minimum(np.maximum(umax, 0), camera.width), np.minimum(np.maximum(vmax, 0), camera.height)
    in_range = (zmax > NEAR) & (zmin < camera.max_depth)
    cand = np.flatnonzero(in_range & (x1 - x0 > 1e-6) & (y1 - y0 > 1e-6))

    # rays: an S x S grid of cell centres in each candidate's box, then the floor's grid over the image
    n = camera.samples
    g = (np.arange(n) + 0.5) / n
    gu = x0[cand, None] + g[None] * (x1 - x0)[cand, None]  # (C, n)
    gv = y0[cand, None] + g[None] * (y1 - y0)[cand, None]
    ru = np.tile(gu, (1, n))  # (C, n*n): u runs fastest, v slowest
    rv = np.repeat(gv, n, axis=1)
    dirs = _rays(camera, fwd, right, down, ru, rv)
    if floor is not None:
        fx, fy = FLOOR_GRID
        fu, fv = np.meshgrid((np.arange(fx) + 0.5) / fx * camera.width, (np.arange(fy) + 0.5) / fy * camera.height)
        dirs = np.concatenate([dirs, _rays(camera, fwd, right, down, fu, fv)])
    live = in_range[boxes.owner]
    tfirst, who = _first_hits(eye, dirs, boxes.boxes[live], boxes.owner[live])

    out = []
    if cand.size:
        m = len(cand) * n * n
        tc, wc = tfirst[:m].reshape(len(cand), n * n), who[:m].reshape(len(cand), n * n)
        mine = (wc == cand[:, None]) & (tc >= camera.min_depth) & (tc <= camera.max_depth)
        hits = mine.sum(axis=1)
        cw, ch = (x1 - x0)[cand] / n, (y1 - y0)[cand] / n
        bx0 = np.maximum(np.where(mine, ru, np.inf).min(axis=1) - cw / 2, 0.0)
        by0 = np.maximum(np.where(mine, rv, np.inf).min(axis=1) - ch / 2, 0.0)
        bx1 = np.minimum(np.where(mine, ru, -np.inf).max(axis=1) + cw / 2, camera.width)
        by1 = np.minimum(np.where(mine, rv, -np.inf).max(axis=1) + ch / 2, camera.height)
        pixels = (x1 - x0)[cand] * (y1 - y0)[cand] * hits / (n * n)
        depth = np.where(mine, tc, 0.0).sum(axis=1) / np.maximum(hits, 1)
        out = [
            Seen(
                boxes.names[thing],
                (float(bx0[k]), float(by0[k]), float(bx1[k]), float(by1[k])),
                float(pixels[k]),
                float(depth[k]),
            )
            for k, thing in enumerate(cand)
            if hits[k] > 0
        ]
    if floor is not None:
        seen = _floor(camera, eye, dirs[-fu.size :], tfirst[-fu.size :], fu.ravel(), fv.ravel(), floor)
        if seen is not None:
            out.append(seen)
    out.sort(key=lambda seen: seen.depth)
    return out


def sees(boxes: BoxSet, camera: CameraModel, pose: tuple[float, float, float], head: tuple[float, float], target: str,
         min_pixels: float, floor: tuple[float, float] | None = None) -> bool:
    """Whether ``target`` is in view from this pose and head with at least ``min_pixels`` visible."""
    return any(s.name == target and s.pixels >= min_pixels for s in look(boxes, camera, *pose, *head, floor))


def _floor(camera: CameraModel, eye, dirs, tbox, u, v, half: tuple[float, float]) -> Seen | None:
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(dirs[:, 2] < -1e-9, -eye[2] / dirs[:, 2], np.inf)
    hx, hy = eye[0] + t * dirs[:, 0], eye[1] + t * dirs[:, 1]
    ok = (
        np.isfinite(t)
        & (t < tbox)
        & (t >= camera.min_depth)
        & (t <= camera.max_depth)
        & (np.abs(hx) <= half[0])
        & (np.abs(hy) <= half[1])
    )
    if not ok.any():
        return None
    fx, fy = FLOOR_GRID
    grid = np.where(ok, t, 0.0).reshape(fy, fx)
    rows, cols = np.flatnonzero(grid.any(axis=1)), np.flatnonzero(grid.any(axis=0))
    cw, ch = camera.width / fx, camera.height / fy
    # the box is the union of the grid cells that see floor; the patch is those cells' depths
    box = (float(cols[0] * cw), float(rows[0] * ch), float((cols[-1] + 1) * cw), float((rows[-1] + 1) * ch))
    patch = grid[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
    return Seen("floor", box, float(camera.width * camera.height * ok.mean()), float(t[ok].mean()), patch)
