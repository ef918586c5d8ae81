"""The camera's view of the served lab, rendered at most at a set rate and only after something moved.

The camera topics and the ground truth's ``found`` atoms share one render: the lab is rendered
again when the scene's version changed (something moved) and the last render is older than
``1 / hz`` seconds, or at once when a fault record needs the view as it is now.
"""

from __future__ import annotations

import time

from vexm_bt.sim.render import CameraModel, RenderResult, render


class View:
    def __init__(self, scene, model: CameraModel, hz: float = 5.0, now=time.monotonic):
        self.scene, self.model, self.period = scene, model, 1.0 / hz
        self.now = now  # the rate's clock: wall time when served, sim time in lockstep (vexm_bt.serve.loopback)
        self.shot: RenderResult | None = None
        self.version = -1
        self.rendered_at = -1e9
        self.renders = 0

    def current(self, fresh: bool = False) -> RenderResult:
        """The latest render; a new one if the scene moved since and it is due (or ``fresh``)."""
        now = self.now()
        stale = self.shot is None or self.version != self.scene.version
        if stale and (fresh or self.shot is None or now - self.rendered_at >= self.period):
            eye, fwd, up = self.scene.robot.camera_pose()
            self.shot = render(self.scene.pb, self.model, eye, fwd, up, self.scene.layout.lighting)
            self.version, self.rendered_at = self.scene.version, now
            self.renders += 1
        return self.shot
