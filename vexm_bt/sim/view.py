"""What the robot's camera sees from a few poses, written as PNGs for people to look at."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vexm_bt.sim.render import CameraModel, colour_depth, render, sensor_depth
from vexm_bt.sim.scene import build_scene

POSES = ("start", "table", "shelf", "toolbox", "person")


def write_views(seed: int, out: Path, width: int = 640, height: int = 480) -> list[Path]:
    """For the scene of ``seed``: RGB and colour-mapped depth from the start and by each landmark, plus an overview."""
    import cv2

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    scene = build_scene(seed)
    camera = CameraModel(width=width, height=height)
    rng = np.random.default_rng(seed)
    written: list[Path] = []
    try:
        body = scene.robot
        for k, where in enumerate(POSES):
            if where != "start":
                prop = scene.layout.props[where]
                body.set_pose(*prop.approach_pose())
                body.set_head(*body.head_angles_to(prop.look_point()))
                scene.sync()
            eye, fwd, up = body.camera_pose()
            shot = render(scene.pb, camera, eye, fwd, up, scene.layout.lighting)
            rgb, depth = out / f"{k}_{where}_rgb.png", out / f"{k}_{where}_depth.png"
            cv2.imwrite(str(rgb), shot.rgb[:, :, ::-1])
            cv2.imwrite(str(depth), colour_depth(sensor_depth(shot.depth, camera, rng), camera))
            written += [rgb, depth]
        # a view from a high corner, robot and all, to see the layout
        w, d = scene.layout.room["size"]
        eye = np.array([-w / 2 + 0.3, -d / 2 + 0.3, 2.3])
        fwd = np.array([0.4, 0.8, 0.0]) - eye
        shot = render(scene.pb, CameraModel(width=width, height=height, hfov=80, vfov=64), eye, fwd / np.linalg.norm(fwd),
                      (0, 0, 1), scene.layout.lighting)
        overview = out / "overview.png"
        cv2.imwrite(str(overview), shot.rgb[:, :, ::-1])
        written.append(overview)
    finally:
        scene.close()
    return written
