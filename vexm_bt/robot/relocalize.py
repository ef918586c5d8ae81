"""Where the base really stands, from the depth camera against the map: relocalisation after a slip.

The odometry does not see the wheels slip: a base that ended turned away or short of its goal
reports the pose it meant to reach, and every check of the robot's place (CloseTo, InFront) and
every look that aims from it is then wrong. This module finds the base's pose from what the depth
camera sees, the way a likelihood-field scan matcher does (the model of AMCL's ``likelihood_field``;
Olson's correlative scan matching for the search):

* :func:`depth_points`: the depth pixels of a frame as points on the floor plane (base frame), the
  floor and the ceiling left out, so that what remains is walls and furniture;
* :class:`MapField`: the map's walls (``walls:`` in the map file) and fixed landmarks' footprints rasterised,
  and for every cell the distance to the nearest of them;
* :func:`relocalize`: the pose within :data:`WINDOW` m of the odometry's, at any heading, whose placing of
  the points lies best on the map: a coarse grid over every heading on a blurred field, then the best
  few refined on a sharp one. The answer says how well it fits and whether it is clearly the one.

The caller (:class:`vexm_bt.worlds.check_rig.RobotCheckRig`) gathers the points in a sweep of the head
and takes the fix only where it is sure; the person, items and open doors are outliers the field
tolerates (only a share of the points need to lie on the map).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence

import numpy as np

from vexm_bt.robot.plane import Rect, wrap

RESOLUTION = 0.025  # m per cell of the field
MARGIN = 1.0  # m of field beyond the map's extent
Z_RANGE = (0.12, 1.9)  # m: points between these heights are walls and furniture (not the floor, not the ceiling)
MIN_RANGE = 0.55  # m from the base's centre: nearer points are the robot's own arm and what it holds
CELL = 0.05  # m: points are thinned to one per cell of this size on the floor plane
MAX_POINTS = 1500
COARSE_POINTS = 300
WINDOW = 0.9  # m: how far from the odometry's position the base may be (a short stop left it 0.7 m back)
COARSE_STEP = (0.1, math.radians(2.0))  # m, rad of the first grid (every heading)
SIGMA = (0.2, 0.05)  # m: the coarse and the fine field's spread
INLIER = 0.08  # m: a point this near the map lies on it
MIN_POINTS = 120  # fewer points than this say too little
MIN_FIT = 0.6  # the least share of points on the map for a fix (right poses fit 0.86-1.0 in the served lab)
CLEARLY = 0.08  # a fix must place this much more of the points on the map than the odometry's pose does, a small
# correction too: a view registered a little off (the head still settling) let the refinement drift the pose 12 cm
DISTINCT = (0.3, math.radians(15))  # m, rad: poses farther apart than either are different answers
CLEARANCE = 0.15  # m from every wall and footprint that the base's centre stands (it cannot stand in a table)
AMBIGUOUS = 0.93  # a different pose fitting this share of the best's points: the view does not tell which
CONFIRM_FIT = 0.8  # one view confirms a pose where this share of its points lies on the map there
CONFIRM_DROP = 0.15  # ... and this share fewer a little off it, every way (the view pins the pose down)
CONFIRM_MOVES = ((0.3, 0.0, 0.0), (-0.3, 0.0, 0.0), (0.0, 0.3, 0.0), (0.0, -0.3, 0.0),
                 (0.0, 0.0, math.radians(8)), (0.0, 0.0, -math.radians(8)))  # m along, m across the heading, rad


def depth_points(depth: np.ndarray, camera, stride: int = 2) -> np.ndarray:
    """(n, 2) floor-plane points (base frame) of the depth pixels between ``Z_RANGE`` in height and ``MIN_RANGE``
    from the base. ``camera``: a :class:`vexm_bt.vision.geometry.CameraPose` in the base frame."""
    vs, us = np.mgrid[0:depth.shape[0]:stride, 0:depth.shape[1]:stride]
    d = depth[vs, us].astype(float)
    ok = np.isfinite(d) & (d > 1e-3)
    pts = camera.back_project(us[ok].astype(float), vs[ok].astype(float), d[ok])
    keep = (pts[:, 2] >= Z_RANGE[0]) & (pts[:, 2] <= Z_RANGE[1]) & (np.hypot(pts[:, 0], pts[:, 1]) >= MIN_RANGE)
    return pts[keep, :2]


def thin(points: np.ndarray, cell: float = CELL, limit: int = MAX_POINTS, seed: int = 0) -> np.ndarray:
    """One point per ``cell`` (the first of each), at most ``limit`` of them (an even random subsample)."""
    if len(points) == 0:
        return points.reshape(0, 2)
    keys = np.floor(points / cell).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    out = points[np.sort(first)]
    if len(out) > limit:
        out = out[np.random.default_rng(seed).choice(len(out), limit, replace=False)]
    return out


class MapField:
    """The map's walls (segments ``(x0, y0, x1, y1)``) and footprints rasterised; per cell the distance to them."""

    def __init__(self, walls: Iterable[Sequence[float]], footprints: Iterable[Rect], resolution: float = RESOLUTION):
        import cv2

        walls = [tuple(float(v) for v in w) for w in walls]
        rects = list(footprints)
        xs = [v for w in walls for v in (w[0], w[2])] + [c[0] for r in rects for c in r.corners()]
        ys = [v for w in walls for v in (w[1], w[3])] + [c[1] for r in rects for c in r.corners()]
        if not xs:
            raise ValueError("the map has no walls and no landmarks to localise against")
        self.resolution = resolution
        self.origin = np.array([min(xs) - MARGIN, min(ys) - MARGIN])
        size = np.ceil((np.array([max(xs), max(ys)]) + MARGIN - self.origin) / resolution).astype(int) + 1
        self.shape = (int(size[1]), int(size[0]))  # rows (y), columns (x)
        occupied = np.zeros(self.shape, np.uint8)
        for r in rects:
            cv2.fillPoly(occupied, [self._cells(np.array(r.corners())).astype(np.int32)], 1)
        for x0, y0, x1, y1 in walls:
            a, b = self._cells(np.array([[x0, y0], [x1, y1]]))
            cv2.line(occupied, tuple(int(v) for v in a), tuple(int(v) for v in b), 1, 1)
        self.distance = cv2.distanceTransform((occupied == 0).astype(np.uint8), cv2.DIST_L2, 5) * resolution
        self.fields = tuple(np.exp(-self.distance ** 2 / (2 * s * s)).astype(np.float32) for s in SIGMA)

    def _cells(self, xy: np.ndarray) -> np.ndarray:
        return np.round((xy - self.origin) / self.resolution).astype(np.int64)

    def lookup(self, grid: np.ndarray, xy: np.ndarray, outside: float = 0.0) -> np.ndarray:
        """``grid`` (one of ``fields`` or ``distance``) at world points ``xy`` (..., 2); ``outside`` off the grid."""
        c = self._cells(xy)
        ok = (c[..., 0] >= 0) & (c[..., 0] < self.shape[1]) & (c[..., 1] >= 0) & (c[..., 1] < self.shape[0])
        out = np.full(c.shape[:-1], outside, dtype=float)
        out[ok] = grid[c[..., 1][ok], c[..., 0][ok]]
        return out

    def clear(self, pose: Sequence[float]) -> bool:
        """Whether a base at ``pose`` stands CLEARANCE or more from every wall and footprint."""
        return float(self.lookup(self.distance, np.array(pose[:2], dtype=float), outside=math.inf)) >= CLEARANCE

    def fit(self, points: np.ndarray, pose: Sequence[float]) -> float:
        """The share of base-frame points that a base at ``pose`` puts within INLIER of the map."""
        if len(points) == 0:
            return 0.0
        return float(np.mean(self.lookup(self.distance, place(points, pose), outside=math.inf) <= INLIER))


def place(points: np.ndarray, pose: Sequence[float]) -> np.ndarray:
    """Base-frame floor points in the world for a base at ``pose`` (x, y, yaw)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return points @ np.array([[c, s], [-s, c]]) + np.array(pose[:2])


@dataclasses.dataclass(frozen=True)
class Fix:
    """What a relocalisation found: ``pose`` (None: no fix, ``reason`` says why), the share of points on the map
    there (``fit``) and at the odometry's pose (``odometry_fit``), the runner-up's share, the points used."""

    pose: tuple[float, float, float] | None
    fit: float
    odometry_fit: float
    runner_up: float
    points: int
    reason: str = ""
    views: int = 0  # the camera views the points came from (set by the caller)

    def to_json(self) -> dict:
        return {"pose": None if self.pose is None else [round(v, 3) for v in self.pose], "fit": round(self.fit, 3),
                "odometry_fit": round(self.odometry_fit, 3), "runner_up": round(self.runner_up, 3),
                "points": self.points, "views": self.views, "reason": self.reason}


def confirm(field: MapField, points: np.ndarray, pose: Sequence[float]) -> Fix | None:
    """``pose`` confirmed by one view's points (base frame), or None where the view cannot confirm it: too few
    points, too few on the map there, or about as many a little off it (a wall seen face on says nothing of where
    along it the base stands; a table top seen from further back still lies on its footprint). The cheap check
    after an ordinary drive; where it fails, a sweep and :func:`relocalize`."""
    points = thin(np.asarray(points, dtype=float).reshape(-1, 2))
    if len(points) < MIN_POINTS:
        return None
    fit = field.fit(points, pose)
    if fit < CONFIRM_FIT:
        return None
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    for along, across, turn in CONFIRM_MOVES:
        moved = (x + along * c - across * s, y + along * s + across * c, yaw + turn)
        if field.fit(points, moved) > fit - CONFIRM_DROP:
            return None
    return Fix(tuple(float(v) for v in pose), fit, fit, 0.0, len(points))


def _coarse(field: MapField, points: np.ndarray, prior: Sequence[float]) -> list[tuple[float, float, float, float]]:
    """Scores of the coarse grid: every heading, positions within WINDOW of the prior's: [(score, x, y, yaw)].
    Positions step by whole cells, so each heading's points are placed once and the shifts are index offsets."""
    step, dyaw = COARSE_STEP
    k = max(1, int(round(step / field.resolution)))  # cells per step
    n = int(round(WINDOW / step))
    grid = field.fields[0].copy()
    grid[0, :] = grid[-1, :] = grid[:, 0] = grid[:, -1] = 0.0  # off the field: clipped onto this zero border
    rows, cols = grid.shape
    flat = grid.ravel()
    offsets = np.arange(-n, n + 1) * k
    ox, oy = (a.ravel() for a in np.meshgrid(offsets, offsets, indexing="ij"))  # (m,) cell shifts
    out = []
    for yaw in prior[2] + np.arange(0.0, 2 * math.pi, dyaw):
        cells = field._cells(place(points, (prior[0], prior[1], yaw)))
        cx = np.clip(cells[None, :, 0] + ox[:, None], 0, cols - 1)
        cy = np.clip(cells[None, :, 1] + oy[:, None], 0, rows - 1)
        scores = flat[cy * cols + cx].sum(axis=1)
        for j in np.argsort(scores)[-3:]:  # the best few of each heading (relocalize keeps distinct ones)
            out.append((float(scores[j]), prior[0] + ox[j] * field.resolution, prior[1] + oy[j] * field.resolution,
                        float(wrap(yaw))))
    return out


def _refine(field: MapField, points: np.ndarray, pose: Sequence[float]) -> tuple[float, float, float]:
    """Hill-climb on the sharp field's likelihood sum from ``pose`` by shrinking steps."""
    grid = field.fields[1]
    x, y, yaw = pose

    def score(p):
        return float(field.lookup(grid, place(points, p)).sum())

    best = score((x, y, yaw))
    for step, dyaw in ((0.05, math.radians(2.0)), (0.02, math.radians(0.8)), (0.008, math.radians(0.3))):
        moved = True
        while moved:
            moved = False
            for ddx, ddy, ddyaw in ((step, 0, 0), (-step, 0, 0), (0, step, 0), (0, -step, 0), (0, 0, dyaw), (0, 0, -dyaw)):
                cand = (x + ddx, y + ddy, wrap(yaw + ddyaw))
                s = score(cand)
                if s > best + 1e-9:
                    best, (x, y, yaw), moved = s, cand, True
    return x, y, yaw


def _within(pose: Sequence[float], prior: Sequence[float]) -> bool:
    return max(abs(pose[0] - prior[0]), abs(pose[1] - prior[1])) <= WINDOW + COARSE_STEP[0]


def _distinct(a: Sequence[float], b: Sequence[float]) -> bool:
    return math.dist(a[:2], b[:2]) > DISTINCT[0] or abs(wrap(a[2] - b[2])) > DISTINCT[1]


def relocalize(field: MapField, points: np.ndarray, odometry: Sequence[float], candidates: int = 6) -> Fix:
    """The base's pose from floor-plane ``points`` (base frame) against ``field``, searched within WINDOW of the
    ``odometry`` pose's position at every heading. A fix only where enough points lie on the map there, clearly
    more than at the odometry's pose (refined a little: a fix of a pose that was right is the pose itself), and no
    different pose fits nearly as well."""
    odometry = tuple(float(v) for v in odometry)
    points = thin(np.asarray(points, dtype=float).reshape(-1, 2))
    if len(points) < MIN_POINTS:
        return Fix(None, 0.0, 0.0, 0.0, len(points), f"too few depth points on walls and furniture ({len(points)})")
    coarse_pts = points if len(points) <= COARSE_POINTS else points[np.linspace(0, len(points) - 1, COARSE_POINTS).astype(int)]
    ranked = sorted(_coarse(field, coarse_pts, odometry), reverse=True)
    seeds: list[tuple[float, float, float]] = []
    for _, x, y, yaw in ranked:
        if all(_distinct((x, y, yaw), s) for s in seeds):
            seeds.append((x, y, yaw))
        if len(seeds) >= candidates:
            break
    refined = [_refine(field, points, s) for s in [odometry, *seeds]]
    # a pose inside the furniture or a wall is no answer, however well the points lie (a view of one flat surface
    # all round put the base in a table)
    # nor one the refinement carried out of the window searched
    fits = [field.fit(points, p) if field.clear(p) and _within(p, odometry) else 0.0 for p in refined]
    odometry_fit = field.fit(points, odometry)
    order = sorted(range(len(refined)), key=lambda i: fits[i], reverse=True)
    best = order[0]
    pose, fit = refined[best], fits[best]
    runner_up = max((fits[i] for i in order[1:] if _distinct(refined[i], pose)), default=0.0)
    if fit < MIN_FIT:
        return Fix(None, fit, odometry_fit, runner_up, len(points), f"the view does not match the map ({fit:.0%} of the points on it)")
    if fit < odometry_fit + CLEARLY:  # nothing fits clearly better than where the odometry says: keep that
        return Fix(odometry, odometry_fit, odometry_fit, runner_up, len(points))
    if not _distinct(pose, odometry):  # the odometry was about right: the small correction
        return Fix(tuple(float(v) for v in pose), fit, odometry_fit, runner_up, len(points))
    if runner_up >= AMBIGUOUS * fit:
        return Fix(None, fit, odometry_fit, runner_up, len(points),
                   f"two poses fit the view alike ({fit:.0%} and {runner_up:.0%} of the points)")
    return Fix(tuple(float(v) for v in pose), fit, odometry_fit, runner_up, len(points))
