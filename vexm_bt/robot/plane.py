"""Plane geometry for the lab: oriented rectangles on the floor, angles and segments (no simulator imports)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np


def wrap(angle: float) -> float:
    """An angle in (-pi, pi]."""
    return math.atan2(math.sin(angle), math.cos(angle))


def yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def quat_yaw(q) -> float:
    x, y, z, w = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


@dataclasses.dataclass(frozen=True)
class Rect:
    """An oriented rectangle on the floor: centre, half sizes along its own x and y, yaw."""

    cx: float
    cy: float
    hx: float
    hy: float
    yaw: float = 0.0

    def to_local(self, x: float, y: float) -> tuple[float, float]:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = x - self.cx, y - self.cy
        return c * dx + s * dy, -s * dx + c * dy

    def to_world(self, lx: float, ly: float) -> tuple[float, float]:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return self.cx + c * lx - s * ly, self.cy + s * lx + c * ly

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        lx, ly = self.to_local(x, y)
        return abs(lx) <= self.hx + margin and abs(ly) <= self.hy + margin

    def distance(self, x: float, y: float) -> float:
        """Distance from a point to the rectangle (0 inside)."""
        lx, ly = self.to_local(x, y)
        return math.hypot(max(abs(lx) - self.hx, 0.0), max(abs(ly) - self.hy, 0.0))

    def encloses(self, other: Rect, margin: float = 1e-6) -> bool:
        """Whether ``other`` lies wholly inside this rectangle."""
        return all(self.contains(x, y, margin) for x, y in other.corners())

    def grown(self, margin: float) -> Rect:
        return dataclasses.replace(self, hx=self.hx + margin, hy=self.hy + margin)

    def corners(self) -> list[tuple[float, float]]:
        return [self.to_world(sx * self.hx, sy * self.hy) for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))]

    @property
    def area(self) -> float:
        return 4 * self.hx * self.hy

    def overlap_area(self, other: Rect, samples: int = 12) -> float:
        """Area of ``other`` inside this rectangle, by sampling (exact enough for relations)."""
        u = (np.arange(samples) + 0.5) / samples * 2 - 1
        gx, gy = np.meshgrid(u * other.hx, u * other.hy)
        hits = sum(self.contains(*other.to_world(float(a), float(b))) for a, b in zip(gx.ravel(), gy.ravel()))
        return other.area * hits / samples**2

    def intersects_segment(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        """Whether segment a-b passes through the rectangle (Liang-Barsky in its frame)."""
        ax, ay = self.to_local(*a)
        bx, by = self.to_local(*b)
        t0, t1 = 0.0, 1.0
        for p_, q_ in ((-(bx - ax), ax + self.hx), (bx - ax, self.hx - ax), (-(by - ay), ay + self.hy), (by - ay, self.hy - ay)):
            if abs(p_) < 1e-12:
                if q_ < 0:
                    return False
                continue
            t = q_ / p_
            if p_ < 0:
                t0 = max(t0, t)
            else:
                t1 = min(t1, t)
            if t0 > t1:
                return False
        return True


def rect_overlap(a: Rect, b: Rect) -> bool:
    """Whether two oriented rectangles overlap (separating axis test)."""
    for r in (a, b):
        for ang in (r.yaw, r.yaw + math.pi / 2):
            axis = np.array([math.cos(ang), math.sin(ang)])
            pa = [float(np.dot(axis, c)) for c in a.corners()]
            pb = [float(np.dot(axis, c)) for c in b.corners()]
            if max(pa) < min(pb) or max(pb) < min(pa):
                return False
    return True
