"""The served lab without its protocols: the scene, the device bridges, the device-level faults and the ground truth.

:class:`LabCore` is what ``vexm sim serve`` (:mod:`.loop`) puts behind the real protocols in real time,
and what the in-process robot (:mod:`.loopback`) drives in lockstep.
"""

from __future__ import annotations

import time
from collections.abc import Iterable

from vexm_bt.atoms import Atom
from vexm_bt.serve.arm import ArmBridge
from vexm_bt.serve.base import BaseBridge
from vexm_bt.serve.faults import ServedFaults
from vexm_bt.serve.head import HeadBridge
from vexm_bt.serve.truth import ServedTruth
from vexm_bt.serve.view import View
from vexm_bt.sim.scene import TIME_STEP

SETTLE_BURST = 14  # physics steps run at once while items settle (the scene wants 12 quiet ones in a burst)


class LabCore:
    """The served lab without its protocols: the scene, the device bridges, the device-level faults and the
    ground truth over one shared render, moved on by :meth:`step`. ``publish(topic, message)`` sends the fault
    records (the rosbridge server's, or an in-process reader's: :mod:`vexm_bt.serve.loopback`)."""

    def __init__(self, seed: int, faults: str, publish, init_atoms: Iterable[Atom] | None = None, camera_hz: float = 5.0,
                 lockstep: bool = False, fault_stream=None):
        from vexm_bt.worlds.sim import SimConfig, SimWorld

        self.world = SimWorld(SimConfig(seed=seed, checks="oracle", search="scan"), init_atoms)
        self.scene, lab = self.world.scene, self.world.lab
        # in lockstep the render's rate counts sim time: wall time there says nothing of what moved
        self.view = View(self.scene, self.world.rig.camera.model, camera_hz, (lambda: self.scene.time) if lockstep else time.monotonic)
        self.truth = ServedTruth(self.scene, self.view)
        self.faults = ServedFaults(faults, seed, lab, self.truth, publish, fault_stream)  # its lines: stderr by default
        self.base = BaseBridge(lab, self.faults)
        self.head = HeadBridge(self.scene)
        self.arm = ArmBridge(lab, self.faults)
        self.steps = 0
        self._physics = 0.0  # s of physics owed to settling items

    def fault_status(self) -> dict:
        """What the truth messages say of the faults: whether one may still come of what just happened."""
        return self.faults.status(motion_pending=self.base.in_motion)

    def step(self, dt: float) -> None:
        """One fixed step: commands into the scene, the scene forward, state out."""
        self.head.step(dt)
        self.base.step(dt)
        self.arm.step(dt)
        self._advance(dt)
        self.faults.step(dt)
        self.base.publish()
        self.arm.publish()
        self.steps += 1

    def _advance(self, dt: float) -> None:
        """Scene.advance, with physics in bursts of at least :data:`SETTLE_BURST` steps.

        The scene tells a falling item has come to rest by a run of quiet physics steps within
        one burst; the small steps of a real-time loop would never make one up.
        """
        scene = self.scene
        start = scene.time
        for tick in scene.tickers:
            tick(dt)
        if scene.unsettled:
            self._physics += dt
            steps = int(self._physics / TIME_STEP + 1e-6)
            if steps >= SETTLE_BURST:
                scene.settle(steps)
                self._physics -= steps * TIME_STEP
        else:
            self._physics = 0.0
        scene.time = start + dt

    def close(self) -> None:
        self.world.close()
