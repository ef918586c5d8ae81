"""Viewpoint relations (left, right, behind) and under, from footprints: shared by the layout, the truth and the
vision checks (which read them from the map and what the camera saw).

Left, right and behind are taken from the robot's point of view, as the paper's relations
are: the viewer stands at the head's pan axis and looks along the head's heading. Only
things in front of the viewer (within 100 degrees of the heading) take part.
"""

from __future__ import annotations

import dataclasses
import math

from vexm_bt.robot.plane import Rect, wrap

FRONT_LIMIT = math.radians(100)
BEHIND_OVERLAP = 0.3  # share of the narrower angular extent the two must have in common
UNDER_OVERLAP = 0.25  # share of the lower thing's footprint under the upper one


@dataclasses.dataclass(frozen=True)
class View:
    """What one thing looks like from the viewer: its bearing interval (rad, left positive) and ranges."""

    lo: float
    hi: float
    centre: float
    near: float
    far: float
    mid: float

    @property
    def width(self) -> float:
        return self.hi - self.lo


def view_of(rect: Rect, vx: float, vy: float, heading: float) -> View | None:
    """The thing's angular extent from the viewer, or None when it is not in front or surrounds the viewer."""
    if rect.contains(vx, vy):
        return None
    centre = wrap(math.atan2(rect.cy - vy, rect.cx - vx) - heading)
    if abs(centre) > FRONT_LIMIT:
        return None
    # bearings relative to the centre's so that a thing straddling the back never wraps
    angles = [centre + wrap(math.atan2(y - vy, x - vx) - heading - centre) for x, y in rect.corners()]
    ranges = [math.hypot(x - vx, y - vy) for x, y in rect.corners()]
    return View(min(angles), max(angles), centre, rect.distance(vx, vy), max(ranges), math.hypot(rect.cx - vx, rect.cy - vy))


def left_of(a: View, b: View) -> bool:
    """a lies wholly to the left of b."""
    return a.lo > b.hi


def behind(a: View, b: View) -> bool:
    """a is further away than b and hidden behind it, in part at least."""
    common = min(a.hi, b.hi) - max(a.lo, b.lo)
    return common >= BEHIND_OVERLAP * max(min(a.width, b.width), 1e-6) and a.near > b.mid


def under(lower: Rect, lower_mid_z: float, upper: Rect, upper_top: float) -> bool:
    """Enough of ``lower``'s footprint lies under ``upper`` and its middle is below the upper's top."""
    if lower_mid_z >= upper_top - 0.02 or lower.area <= 0:
        return False
    return upper.overlap_area(lower) >= UNDER_OVERLAP * lower.area
