"""The PTU-46 bridge of ``vexm sim serve``: where the emulated unit's axes are, the simulated head is.

The PTU-46 emulator (:mod:`vexm_bt.emulate.ptu46`) runs the axes at their set speeds and calls
:meth:`HeadBridge.moved` from its thread; the main loop turns the head there. Angles are the
driver's: pan positive to the left, tilt positive up, radians.
"""

from __future__ import annotations

import threading


class HeadBridge:
    """A :class:`~vexm_bt.emulate.ptu46.PTU46Backend` over the simulated head."""

    def __init__(self, scene):
        self.scene = scene
        self._lock = threading.Lock()
        self._wanted: tuple[float, float] | None = None

    def start(self) -> tuple[float, float]:
        """Where the head is as the scene was built (the unit powers on there)."""
        return self.scene.robot.head()

    def moved(self, pan: float, tilt: float) -> None:
        with self._lock:
            self._wanted = (pan, tilt)

    def step(self, dt: float) -> None:
        with self._lock:
            wanted, self._wanted = self._wanted, None
        if wanted is not None and wanted != self.scene.robot.head():
            self.scene.robot.set_head(*wanted)
            self.scene.touch()
