"""Mental maps (Puja et al., Sec. V): everything the robot knows about its view, drawn as one small image.

On black, each detected object's box is filled with its class colour; where a depth patch
is given (the segmented depth inside the box, metres, 0 where there is no reading or the
pixel is not the object's) the colour's brightness follows the depth, nearer brighter; a
line in the relation's colour joins the centres of two boxes in a relation. The same
renderer serves the visual stream and the visual-search environment, so it knows nothing
about where its detections come from.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence

import numpy as np

# the lab language's object classes (domains/pddl/lab): their order is the one-hot order
CLASSES: tuple[str, ...] = (
    "bottle",
    "chair",
    "cup",
    "floor",
    "hammer",
    "person",
    "spraybottle",
    "screwdriver",
    "shelf",
    "toolbox",
    "tvmonitor",
    "table",
    "door",
    "spanner",
    "robothand",
    "hand",
)

# one colour per class, far apart in hue so a 64x48 map still tells them apart
PALETTE: dict[str, tuple[int, int, int]] = {
    "bottle": (0, 200, 255),
    "chair": (128, 64, 255),
    "cup": (255, 255, 0),
    "floor": (90, 70, 50),
    "hammer": (255, 0, 128),
    "person": (255, 160, 120),
    "spraybottle": (0, 255, 0),
    "screwdriver": (255, 0, 0),
    "shelf": (160, 110, 40),
    "toolbox": (200, 0, 200),
    "tvmonitor": (60, 60, 255),
    "table": (200, 200, 200),
    "door": (120, 160, 100),
    "spanner": (255, 128, 0),
    "robothand": (0, 128, 128),
    "hand": (255, 220, 180),
}
UNKNOWN_COLOUR = (128, 128, 128)

# the language's binary relations
RELATION_COLOURS: dict[str, tuple[int, int, int]] = {
    "on": (255, 255, 255),
    "inside": (255, 0, 255),
    "holding": (0, 255, 255),
    "closeto": (255, 255, 128),
    "left": (128, 255, 128),
    "right": (128, 128, 255),
    "behind": (255, 128, 128),
    "under": (128, 255, 255),
    "infront": (255, 200, 0),
}

REFERENCE_SIZE = (320, 240)  # the camera image (W, H) detection boxes are measured in
DEPTH_RANGE = (0.8, 3.5)  # the Xtion's working range (m): the brightness scale
MIN_BRIGHTNESS = 0.3  # the far end of the depth range: dim but never black, so far things still show
UNSEGMENTED_BRIGHTNESS = 0.15  # box pixels the segmentation did not give to the object
BACKGROUND = frozenset({"floor"})  # classes under everything else: drawn first, whatever their depth


@dataclasses.dataclass(frozen=True)
class Detection:
    """One detected object: class, box (x0, y0, x1, y1) in reference-image pixels, score, optional depth.

    ``depth`` is the segmented depth inside the box (an HxW array in metres, 0 where the
    pixel has no reading or is not the object's), or one number for the whole box.
    """

    cls: str
    box: tuple[float, float, float, float]
    score: float = 1.0
    depth: np.ndarray | float | None = None

    @property
    def centre(self) -> tuple[float, float]:
        x0, y0, x1, y1 = self.box
        return (x0 + x1) / 2, (y0 + y1) / 2

    @property
    def area(self) -> float:
        x0, y0, x1, y1 = self.box
        return max(x1 - x0, 0.0) * max(y1 - y0, 0.0)

    def median_depth(self) -> float | None:
        """The median of the valid depth readings, or None without any."""
        if self.depth is None:
            return None
        d = np.asarray(self.depth, dtype=float).ravel()
        d = d[np.isfinite(d) & (d > 0)]
        return float(np.median(d)) if d.size else None


@dataclasses.dataclass(frozen=True)
class Relation:
    """A relation found between two detections, by their indices in the detection list."""

    name: str
    a: int
    b: int


def class_index(cls: str) -> int:
    """The position of a class in :data:`CLASSES` (the one-hot order)."""
    return CLASSES.index(cls)


def brightness(depth: np.ndarray | float, depth_range: tuple[float, float] = DEPTH_RANGE) -> np.ndarray:
    """Brightness in [MIN_BRIGHTNESS, 1] for depths in metres, nearer brighter; 0 readings get UNSEGMENTED_BRIGHTNESS."""
    d = np.asarray(depth, dtype=float)
    lo, hi = depth_range
    frac = np.clip((d - lo) / (hi - lo), 0.0, 1.0)
    out = 1.0 - (1.0 - MIN_BRIGHTNESS) * frac
    return np.where(np.isfinite(d) & (d > 0), out, UNSEGMENTED_BRIGHTNESS)


def _pixels(box: Sequence[float], sx: float, sy: float, w: int, h: int) -> tuple[int, int, int, int] | None:
    # every box that reaches the map covers at least one pixel: small far objects must not vanish
    x0, y0, x1, y1 = (float(v) for v in box)
    if x1 <= x0 or y1 <= y0:
        return None
    ix0, iy0 = int(np.floor(x0 * sx)), int(np.floor(y0 * sy))
    ix1, iy1 = max(int(np.ceil(x1 * sx)), ix0 + 1), max(int(np.ceil(y1 * sy)), iy0 + 1)
    ix0, iy0, ix1, iy1 = max(ix0, 0), max(iy0, 0), min(ix1, w), min(iy1, h)
    if ix1 <= ix0 or iy1 <= iy0:
        return None
    return ix0, iy0, ix1, iy1


def _resample(patch: np.ndarray, rows: int, cols: int) -> np.ndarray:
    # nearest neighbour: interpolating would blend real depths with the 0s of missing readings
    ph, pw = patch.shape
    ri = np.minimum((np.arange(rows) + 0.5) * ph / rows, ph - 1).astype(int)
    ci = np.minimum((np.arange(cols) + 0.5) * pw / cols, pw - 1).astype(int)
    return patch[np.ix_(ri, ci)]


def _line(img: np.ndarray, a: tuple[float, float], b: tuple[float, float], colour: tuple[int, int, int]) -> None:
    h, w = img.shape[:2]
    n = int(max(abs(b[0] - a[0]), abs(b[1] - a[1]))) + 2
    xs = np.clip(np.rint(np.linspace(a[0], b[0], n)).astype(int), 0, w - 1)
    ys = np.clip(np.rint(np.linspace(a[1], b[1], n)).astype(int), 0, h - 1)
    img[ys, xs] = colour


def render_mental_map(
    detections: Sequence[Detection],
    relations: Iterable[Relation | tuple[str, int, int]] = (),
    size: tuple[int, int] = (64, 48),
    reference: tuple[int, int] = REFERENCE_SIZE,
    depth_range: tuple[float, float] = DEPTH_RANGE,
) -> np.ndarray:
    """The mental map of some detections and relations: a uint8 image of shape (H, W, 3).

    Args:
        detections: boxes in pixels of an image of size ``reference``.
        relations: ``Relation`` or ``(name, i, j)`` with indices into ``detections``;
            relations naming a detection that is not there are skipped.
        size: the map's (W, H).
        reference: the (W, H) of the image the boxes were measured in.
        depth_range: depths (m) mapped to full and to least brightness.
    """
    w, h = size
    img = np.zeros((h, w, 3), dtype=np.uint8)
    sx, sy = w / reference[0], h / reference[1]

    # the floor first, then far things, so nearer boxes are drawn over them; without depth, bigger boxes count as further
    def order(k: int) -> tuple[bool, float, float]:
        d = detections[k].median_depth()
        return (detections[k].cls not in BACKGROUND, -(d if d is not None else np.inf), -detections[k].area)

    for k in sorted(range(len(detections)), key=order):
        det = detections[k]
        px = _pixels(det.box, sx, sy, w, h)
        if px is None:
            continue
        x0, y0, x1, y1 = px
        colour = np.array(PALETTE.get(det.cls, UNKNOWN_COLOUR), dtype=float)
        if det.depth is None:
            img[y0:y1, x0:x1] = colour.astype(np.uint8)
            continue
        depth = np.asarray(det.depth, dtype=float)
        if depth.ndim == 0:
            img[y0:y1, x0:x1] = (colour * brightness(depth, depth_range)).astype(np.uint8)
            continue
        # the patch spans the detection's box; crop it to the part of the box inside the map
        bx0, by0, bx1, by1 = (float(v) for v in det.box)
        full = _resample(
            depth,
            max(int(np.ceil(by1 * sy)) - int(np.floor(by0 * sy)), 1),
            max(int(np.ceil(bx1 * sx)) - int(np.floor(bx0 * sx)), 1),
        )
        oy, ox = y0 - int(np.floor(by0 * sy)), x0 - int(np.floor(bx0 * sx))
        patch = full[oy : oy + (y1 - y0), ox : ox + (x1 - x0)]
        img[y0 : y0 + patch.shape[0], x0 : x0 + patch.shape[1]] = (brightness(patch, depth_range)[..., None] * colour).astype(
            np.uint8
        )

    for rel in relations:
        name, a, b = (rel.name, rel.a, rel.b) if isinstance(rel, Relation) else rel
        if not (0 <= a < len(detections) and 0 <= b < len(detections)):
            continue
        (ax, ay), (bx, by) = detections[a].centre, detections[b].centre
        _line(img, (ax * sx, ay * sy), (bx * sx, by * sy), RELATION_COLOURS.get(name, UNKNOWN_COLOUR))
    return img
