"""What the segmented boxes say about space: 3-D points in the robot's base frame and relation features.

Segmented pixels are back-projected with the camera's intrinsics and its pose in the base frame
(x ahead, z up, origin on the floor under the robot's centre; on a robot the PTU's angles give
the pose). From the points of one object come *unary* features (where it is from the robot and
from the head's viewpoint, how tall); from two objects, *pair* features: their vertical and
horizontal arrangement, their bearings and ranges from the viewer, and the nine volume-volume
configurations of their boxes extended by their depth intervals (Egenhofer's eight: disjoint,
meet, overlap, equal, inside, contains, covered-by, covers; and a ninth, separated in depth
while overlapping in the image: one in front of the other). The relation models read these.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

MAX_POINTS = 400  # per object: a subsample keeps the pair features cheap
TOUCH = 0.04  # volumes closer than this (relative to their size) meet
PAN_AXIS = (-0.15, 0.0)  # the PTU's pan axis on the base (x, y): the viewer of left/right/behind
CONFIGURATIONS = ("disjoint", "meet", "overlap", "equal", "inside", "contains", "covered_by", "covers", "separated_in_depth")


@dataclasses.dataclass(frozen=True)
class CameraPose:
    """Intrinsics and the camera's eye, forward and up in the base frame."""

    fx: float
    fy: float
    cx: float
    cy: float
    eye: np.ndarray
    forward: np.ndarray
    up: np.ndarray

    @classmethod
    def of(cls, intrinsics, placement) -> CameraPose:
        """From a camera's :class:`~vexm_bt.drivers.base.Intrinsics` and its (eye, forward, up) in the base frame."""
        eye, forward, up = placement
        k = intrinsics
        return cls(k.fx, k.fy, k.cx, k.cy, eye, forward, up)

    @property
    def right(self) -> np.ndarray:
        return np.cross(self.forward, self.up)

    def heading(self) -> float:
        """The head's heading in the base frame (the camera's forward on the floor plane)."""
        return math.atan2(self.forward[1], self.forward[0])

    def project(self, point) -> tuple[float, float, float]:
        """A base-frame point's pixel (u right, v down) and axial depth; the inverse of :meth:`back_project`."""
        u, v, depth = self.project_points(np.asarray(point, dtype=float)[None, :])
        return float(u[0]), float(v[0]), float(depth[0])

    def project_points(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`project` of (n, 3) base-frame points: pixels u, v (nan behind the camera) and axial depths."""
        rel = points - self.eye
        depth = rel @ self.forward
        ahead = depth > 1e-6
        safe = np.where(ahead, depth, 1.0)
        u = np.where(ahead, self.cx + (rel @ self.right) * self.fx / safe - 0.5, math.nan)
        v = np.where(ahead, self.cy - (rel @ self.up) * self.fy / safe - 0.5, math.nan)
        return u, v, depth

    def on_floor(self, u: float, v: float) -> np.ndarray | None:
        """Where the ray through pixel (u, v) meets the floor (z = 0, base frame), or None where it does not."""
        ray = self.forward + (u + 0.5 - self.cx) / self.fx * self.right - (v + 0.5 - self.cy) / self.fy * self.up
        if ray[2] >= -1e-9:
            return None
        return self.eye - self.eye[2] / ray[2] * ray

    def back_project(self, us: np.ndarray, vs: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """(n, 3) base-frame points of pixels (u right, v down) with axial depths (m)."""
        x = (us + 0.5 - self.cx) * depth / self.fx
        y = (vs + 0.5 - self.cy) * depth / self.fy
        return self.eye + depth[:, None] * self.forward + x[:, None] * self.right - y[:, None] * self.up


@dataclasses.dataclass
class ObjectGeometry:
    """One segmented object: its box (image pixels), base-frame points and their summary."""

    box: tuple[float, float, float, float]
    points: np.ndarray  # (n, 3), n <= MAX_POINTS
    depth_lo: float
    depth_hi: float

    @property
    def has_points(self) -> bool:
        return len(self.points) > 0


def object_geometry(box, us: np.ndarray, vs: np.ndarray, depth: np.ndarray, pose: CameraPose,
                    rng: np.random.Generator | None = None) -> ObjectGeometry:
    """Back-project an object's segmented pixels (subsampled to MAX_POINTS, evenly when no ``rng``)."""
    n = len(depth)
    if n > MAX_POINTS:
        pick = np.sort(rng.choice(n, MAX_POINTS, replace=False)) if rng is not None else np.linspace(0, n - 1, MAX_POINTS).astype(int)
        us, vs, depth = us[pick], vs[pick], depth[pick]
    points = pose.back_project(us.astype(float), vs.astype(float), depth.astype(float)) if n else np.zeros((0, 3))
    lo, hi = (float(np.percentile(depth, 5)), float(np.percentile(depth, 95))) if n else (0.0, 0.0)
    return ObjectGeometry(tuple(float(v) for v in box), points, lo, hi)


def _pct(values: np.ndarray, q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else 0.0


def _view(obj: ObjectGeometry, pose: CameraPose) -> tuple[float, float, float, float, float]:
    """Bearing interval (lo, hi, centre; rad, left positive) and near and middle range from the viewer."""
    if not obj.has_points:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    heading = pose.heading()
    dx, dy = obj.points[:, 0] - PAN_AXIS[0], obj.points[:, 1] - PAN_AXIS[1]
    bearing = np.angle(np.exp(1j * (np.arctan2(dy, dx) - heading)))
    rng_ = np.hypot(dx, dy)
    return _pct(bearing, 3), _pct(bearing, 97), float(np.median(bearing)), _pct(rng_, 5), float(np.median(rng_))


UNARY_NAMES = ("has_points", "near", "centre_dist", "bearing", "bearing_lo", "bearing_hi", "z_lo", "z_hi", "height",
               "x_extent", "y_extent", "log_points", "box_cx", "box_cy", "box_w", "box_h", "box_bottom")


def unary_features(obj: ObjectGeometry, image_size: tuple[int, int]) -> np.ndarray:
    """Where an object is from the robot's centre (the origin) and how it extends; box terms as image fractions."""
    w, h = image_size
    x0, y0, x1, y1 = obj.box
    boxf = [(x0 + x1) / 2 / w, (y0 + y1) / 2 / h, (x1 - x0) / w, (y1 - y0) / h, y1 / h]
    if not obj.has_points:
        return np.array([0.0] * 12 + boxf)
    p = obj.points
    horiz = np.hypot(p[:, 0], p[:, 1])
    c = np.median(p, axis=0)
    bearing = np.arctan2(p[:, 1], p[:, 0])
    return np.array([1.0, _pct(horiz, 3), math.hypot(c[0], c[1]), math.atan2(c[1], c[0]), _pct(bearing, 3), _pct(bearing, 97),
                     _pct(p[:, 2], 3), _pct(p[:, 2], 97), _pct(p[:, 2], 97) - _pct(p[:, 2], 3),
                     _pct(p[:, 0], 97) - _pct(p[:, 0], 3), _pct(p[:, 1], 97) - _pct(p[:, 1], 3), math.log1p(len(p)), *boxf])


def configurations(a: ObjectGeometry, b: ObjectGeometry) -> np.ndarray:
    """Soft membership (summing to 1) of the two volumes (box x depth interval) in the nine configurations."""
    va = np.array([[a.box[0], a.box[2]], [a.box[1], a.box[3]], [a.depth_lo, a.depth_hi]])
    vb = np.array([[b.box[0], b.box[2]], [b.box[1], b.box[3]], [b.depth_lo, b.depth_hi]])
    if not (a.has_points and b.has_points):
        va[2], vb[2] = (0.0, 1.0), (0.0, 1.0)  # no depth: the image alone
    scale = np.maximum(np.maximum(va[:, 1] - va[:, 0], vb[:, 1] - vb[:, 0]), [1.0, 1.0, 0.05])
    inter = np.clip(np.minimum(va[:, 1], vb[:, 1]) - np.maximum(va[:, 0], vb[:, 0]), 0, None)
    gap = np.max((np.maximum(va[:, 0], vb[:, 0]) - np.minimum(va[:, 1], vb[:, 1])) / scale)
    size_a, size_b = np.prod(np.maximum(va[:, 1] - va[:, 0], 1e-6) / scale), np.prod(np.maximum(vb[:, 1] - vb[:, 0], 1e-6) / scale)
    common = np.prod(inter / scale)
    in_a, in_b = common / size_a, common / size_b  # shares of each volume inside the other
    border = np.min(np.abs(np.concatenate([va[:, 0] - vb[:, 0], va[:, 1] - vb[:, 1]]) / np.concatenate([scale, scale])))
    touching = 1 / (1 + math.exp(min((border - TOUCH) / 0.01, 60.0)))
    sig = lambda x, s=0.05: 1 / (1 + math.exp(min(-x / s, 60.0)))  # noqa: E731
    image_overlap = sig(min(inter[0] / scale[0], inter[1] / scale[1]) - 0.02)
    depth_apart = sig((max(va[2, 0], vb[2, 0]) - min(va[2, 1], vb[2, 1])) / scale[2] - TOUCH)
    scores = np.array([
        sig(gap - TOUCH) * (1 - image_overlap * depth_apart),  # disjoint
        sig(TOUCH - abs(gap)),  # meet
        sig(-gap - TOUCH) * (1 - sig(in_a - 0.9)) * (1 - sig(in_b - 0.9)),  # overlap
        sig(in_a - 0.85) * sig(in_b - 0.85),  # equal
        sig(in_a - 0.9) * (1 - sig(in_b - 0.85)) * (1 - touching),  # a inside b
        sig(in_b - 0.9) * (1 - sig(in_a - 0.85)) * (1 - touching),  # a contains b
        sig(in_a - 0.9) * (1 - sig(in_b - 0.85)) * touching,  # a covered by b
        sig(in_b - 0.9) * (1 - sig(in_a - 0.85)) * touching,  # a covers b
        image_overlap * depth_apart,  # one in front of the other
    ]) + 1e-6
    return scores / scores.sum()


PAIR_NAMES = (
    "both_points", "a_z_lo", "a_z_hi", "b_z_lo", "b_z_hi", "a_bottom_to_b_top", "a_mid_to_b_top", "a_top_to_b_bottom",
    "a_share_over_b", "a_centre_over_b", "horiz_centre_dist", "centre_dist", "min_dist", "a_in_b_x", "a_in_b_y",
    "left_gap", "right_gap", "bearing_overlap", "a_near_minus_b_mid", "a_mid_minus_b_mid", "a_near_minus_b_near",
    "box_iou", "inter_over_a", "inter_over_b", "dcx", "dcy", "a_bottom_minus_b_top_px", "a_bottom_minus_b_bottom_px",
    *(f"cfg_{c}" for c in CONFIGURATIONS),
)


def pair_features(a: ObjectGeometry, b: ObjectGeometry, pose: CameraPose, image_size: tuple[int, int]) -> np.ndarray:
    """How ``a`` stands to ``b``: heights, horizontal arrangement, viewer bearings and ranges, boxes, configurations."""
    w, h = image_size
    ax0, ay0, ax1, ay1 = a.box
    bx0, by0, bx1, by1 = b.box
    ix = max(0.0, min(ax1, bx1) - max(ax0, bx0))
    iy = max(0.0, min(ay1, by1) - max(ay0, by0))
    area_a, area_b = max((ax1 - ax0) * (ay1 - ay0), 1.0), max((bx1 - bx0) * (by1 - by0), 1.0)
    inter = ix * iy
    boxes = [inter / (area_a + area_b - inter), inter / area_a, inter / area_b, ((ax0 + ax1) - (bx0 + bx1)) / 2 / w,
             ((ay0 + ay1) - (by0 + by1)) / 2 / h, (ay1 - by0) / h, (ay1 - by1) / h]
    cfg = list(configurations(a, b))
    if not (a.has_points and b.has_points):
        return np.array([0.0] * 21 + boxes + cfg)
    pa, pb = a.points, b.points
    az_lo, az_hi, bz_lo, bz_hi = _pct(pa[:, 2], 3), _pct(pa[:, 2], 97), _pct(pb[:, 2], 3), _pct(pb[:, 2], 97)
    bx_lo, bx_hi, by_lo, by_hi = _pct(pb[:, 0], 3) - 0.03, _pct(pb[:, 0], 97) + 0.03, _pct(pb[:, 1], 3) - 0.03, _pct(pb[:, 1], 97) + 0.03
    over = (pa[:, 0] >= bx_lo) & (pa[:, 0] <= bx_hi) & (pa[:, 1] >= by_lo) & (pa[:, 1] <= by_hi)
    ca, cb = np.median(pa, axis=0), np.median(pb, axis=0)
    sa, sb = pa[:: max(len(pa) // 60, 1)], pb[:: max(len(pb) // 60, 1)]
    dists = np.linalg.norm(sa[:, None, :] - sb[None, :, :], axis=-1)
    ex = min(ca[0] - bx_lo, bx_hi - ca[0])  # > 0: a's centre within b's x extent
    ey = min(ca[1] - by_lo, by_hi - ca[1])
    lo_a, hi_a, _, near_a, mid_a = _view(a, pose)
    lo_b, hi_b, _, near_b, mid_b = _view(b, pose)
    common = min(hi_a, hi_b) - max(lo_a, lo_b)
    geometry = [1.0, az_lo, az_hi, bz_lo, bz_hi, az_lo - bz_hi, float(np.median(pa[:, 2])) - bz_hi, az_hi - bz_lo,
                float(over.mean()), float(ex > 0 and ey > 0), math.hypot(ca[0] - cb[0], ca[1] - cb[1]),
                float(np.linalg.norm(ca - cb)), _pct(dists.ravel(), 2), ex, ey,
                lo_a - hi_b, lo_b - hi_a, common / max(min(hi_a - lo_a, hi_b - lo_b), 1e-3), near_a - mid_b, mid_a - mid_b,
                near_a - near_b]
    return np.array(geometry + boxes + cfg)
