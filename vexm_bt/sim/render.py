"""The Xtion-like RGB-D camera: rendering with pybullet's CPU renderer, and the depth sensor's flaws."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from vexm_bt.drivers.base import Intrinsics
from vexm_bt.robot.xtion import XTION


@dataclasses.dataclass(frozen=True)
class CameraModel:
    """Resolution, field of view and depth behaviour of an Asus Xtion PRO Live."""

    width: int = XTION.width
    height: int = XTION.height
    hfov: float = XTION.hfov  # degrees
    vfov: float = XTION.vfov
    near: float = 0.05  # clip planes of the renderer, not of the sensor
    far: float = 12.0
    min_depth: float = XTION.min_depth  # the sensor reads nothing nearer or further
    max_depth: float = XTION.max_depth
    dropout: float = 0.01  # share of pixels that randomly read nothing
    edge_dropout: float = 0.5  # chance a pixel on a depth edge reads nothing

    @classmethod
    def from_config(cls, cfg: dict | None, width: int | None = None, height: int | None = None) -> CameraModel:
        cfg = dict(cfg or {})
        if width:
            cfg["width"] = width
        if height:
            cfg["height"] = height
        fields = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in cfg.items() if k in fields})

    @property
    def intrinsics(self) -> Intrinsics:
        return Intrinsics.from_fov(self.width, self.height, self.hfov, self.vfov)

    def projection(self) -> list[float]:
        """An OpenGL projection whose pixels match :attr:`intrinsics` exactly."""
        from vexm_bt.sim.bullet import pybullet as p

        k, n = self.intrinsics, self.near
        return list(p.computeProjectionMatrix(-n * k.cx / k.fx, n * (k.width - k.cx) / k.fx,
                                              -n * (k.height - k.cy) / k.fy, n * k.cy / k.fy, n, self.far))


@dataclasses.dataclass
class RenderResult:
    """One rendered view: RGB (HxWx3 uint8), true z-depth (HxW float32 m) and pybullet's packed segmentation."""

    rgb: np.ndarray
    depth: np.ndarray
    seg: np.ndarray


def render(pb, camera: CameraModel, eye, forward, up, lighting: dict | None = None) -> RenderResult:
    """Render the view from ``eye`` along ``forward`` with the CPU (tiny) renderer."""
    from vexm_bt.sim.bullet import pybullet as p

    eye = np.asarray(eye, dtype=float)
    view = pb.computeViewMatrix(eye.tolist(), (eye + np.asarray(forward)).tolist(), list(up))
    w, h, rgba, zbuf, seg = pb.getCameraImage(camera.width, camera.height, view, camera.projection(),
                                              renderer=p.ER_TINY_RENDERER, shadow=0,
                                              flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX, **(lighting or {}))
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3].copy()
    zbuf = np.asarray(zbuf, dtype=np.float64).reshape(h, w)
    n, f = camera.near, camera.far
    depth = (f * n / (f - (f - n) * zbuf)).astype(np.float32)
    seg = np.asarray(seg, dtype=np.int64).reshape(h, w)
    depth[seg < 0] = 0.0  # nothing there: no return
    return RenderResult(rgb, depth, seg)


def sensor_depth(depth: np.ndarray, camera: CameraModel, rng: np.random.Generator) -> np.ndarray:
    """What the depth sensor reports: noisy, quantised, with holes; 0 where it reads nothing.

    Axial noise grows with the square of the range (Nguyen et al. 2012, Kinect-class
    sensors); the sensor sees nothing outside [min_depth, max_depth], drops a few pixels at
    random and many on depth edges, where the structured light breaks up.
    """
    z = depth.astype(np.float64)
    sigma = 0.0012 + 0.0019 * np.square(np.maximum(z - 0.4, 0.0))
    out = z + rng.standard_normal(z.shape) * sigma
    out = np.round(out * 1000.0) / 1000.0  # millimetre steps, as the device reports
    missing = (out < camera.min_depth) | (out > camera.max_depth) | (rng.random(z.shape) < camera.dropout)
    gy, gx = np.gradient(z)
    edges = np.hypot(gx, gy) > 0.05 * np.maximum(z, 1e-3)
    missing |= edges & (rng.random(z.shape) < camera.edge_dropout)
    out[missing] = 0.0
    return out.astype(np.float32)


def colour_depth(depth: np.ndarray, camera: CameraModel) -> np.ndarray:
    """A colour-mapped depth image (BGR uint8) for people to look at; holes black."""
    import cv2

    lo, hi = camera.min_depth, camera.max_depth
    scaled = np.clip((depth - lo) / (hi - lo), 0.0, 1.0)
    img = cv2.applyColorMap((255 * (1.0 - scaled)).astype(np.uint8), cv2.COLORMAP_JET)
    img[depth <= 0] = 0
    return img


def fov_ok(camera: CameraModel) -> bool:
    """Whether the FOV pair agrees with the image's aspect ratio within 1%."""
    ratio = math.tan(math.radians(camera.hfov) / 2) / math.tan(math.radians(camera.vfov) / 2)
    return abs(ratio / (camera.width / camera.height) - 1) < 0.01
